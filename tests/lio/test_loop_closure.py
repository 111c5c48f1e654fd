"""Loop closure's candidates: a place seen again after the boat went away and came back is closed (and the
registration recovers the estimate's offset); a boat holding station closes nothing to its own recent
keyframes, however long it stays."""

from __future__ import annotations

import numpy as np

from pierlio.lio.config import EstimatorConfig
from pierlio.lio.loop_closure import LoopCloser
from tests.lio.scenes import pose, scan_at

SECOND = 1_000_000_000
CONFIG = EstimatorConfig()


def _closer() -> LoopCloser:
    return LoopCloser(CONFIG.loops, CONFIG.keyframes, CONFIG.frontend)


def _search_every_keyframe(
    closer: LoopCloser, k: int, points_B: np.ndarray, T_L_B: np.ndarray, poses: dict[int, np.ndarray]
) -> tuple[int, np.ndarray, np.ndarray] | None:
    """Search now, whatever ``every_n_keyframes`` says (the search counts its calls)."""
    for _ in range(CONFIG.loops.every_n_keyframes):
        found = closer.search(k, points_B, T_L_B, lambda keys: {i: poses[i] for i in keys if i in poses})
        if found is not None:
            return found
    return None


def test_a_boat_holding_station_closes_no_loop_to_itself() -> None:
    rng = np.random.default_rng(1)
    closer = _closer()
    poses: dict[int, np.ndarray] = {}
    T = pose(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(30):  # a keyframe every 5 s for 150 s, the estimate jittering by a centimetre
        T_k = T.copy()
        T_k[:3, 3] += rng.normal(0.0, 0.01, 3)
        poses[k] = T_k
        closer.consider(k, k * 5 * SECOND, scan_at(rng, T, end_wall=True), T_k[:3, 3])
        assert _search_every_keyframe(closer, k, scan_at(rng, T, end_wall=True), T_k, poses) is None


def test_a_boat_heaving_in_waves_on_station_does_not_count_its_heave_as_travel() -> None:
    # In 30 cm waves a keyframe comes every second (by rotation), each ~0.16 m off the last, mostly heave: summed
    # keyframe to keyframe that is 8 m of "path" in under a minute, and a loop to itself after it.
    rng = np.random.default_rng(3)
    closer = _closer()
    poses: dict[int, np.ndarray] = {}
    T = pose(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(150):
        T_k = T.copy()
        T_k[:3, 3] += [0.03 * np.sin(0.5 * k), 0.02 * rng.normal(), 0.08 * (-1.0) ** k]
        poses[k] = T_k
        closer.consider(k, k * SECOND, scan_at(rng, T, end_wall=True), T_k[:3, 3])
        assert _search_every_keyframe(closer, k, scan_at(rng, T, end_wall=True), T_k, poses) is None, k


def _out_and_back(rng: np.random.Generator, closer: LoopCloser, poses: dict[int, np.ndarray]) -> int:
    """Keyframes out 8 m and back to 2 m, every 6 s; returns the next keyframe's index."""
    xs = [0.0, 2.0, 4.0, 6.0, 8.0, 6.0, 4.0, 2.0]
    for k, x in enumerate(xs):
        poses[k] = pose(x, 0.0, 0.0, 0.0, 0.0, 0.0)
        closer.consider(k, k * 6 * SECOND, scan_at(rng, poses[k], end_wall=True), poses[k][:3, 3])
    return len(xs)


def test_a_loop_is_not_closed_again_from_the_same_place_until_the_boat_moves_on() -> None:
    rng = np.random.default_rng(4)
    closer = _closer()
    poses: dict[int, np.ndarray] = {}
    k = _out_and_back(rng, closer, poses)
    home = pose(0.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    poses[k] = home
    closer.consider(k, k * 6 * SECOND, scan_at(rng, home, end_wall=True), home[:3, 3])
    assert _search_every_keyframe(closer, k, scan_at(rng, home, end_wall=True), home, poses) is not None
    for j in range(k + 1, k + 30):  # then holding station there, a keyframe a second
        poses[j] = home
        closer.consider(j, (k * 6 + j - k) * SECOND, scan_at(rng, home, end_wall=True), home[:3, 3])
        assert _search_every_keyframe(closer, j, scan_at(rng, home, end_wall=True), home, poses) is None, j
    # Out 2 m along the quay and back home: a loop again (to the first keyframes, old and far back the path).
    j = k + 30
    for x in (1.5, 2.5, 1.5, 0.5):
        poses[j] = pose(x, 0.0, 0.0, 0.0, 0.0, 0.0)
        closer.consider(j, (k * 6 + j - k) * SECOND, scan_at(rng, poses[j], end_wall=True), poses[j][:3, 3])
        j += 1
    assert _search_every_keyframe(closer, j - 1, scan_at(rng, home, end_wall=True), poses[j - 1], poses) is not None


def test_a_return_after_an_excursion_is_closed_and_corrects_the_estimate() -> None:
    rng = np.random.default_rng(2)
    closer = _closer()
    poses: dict[int, np.ndarray] = {}
    k = _out_and_back(rng, closer, poses)
    truth = pose(0.5, 0.0, 0.0, 0.0, 0.0, 0.0)
    estimate = pose(0.65, -0.1, 0.0, 0.0, 0.0, 1.0)  # drifted on the way
    poses[k] = estimate
    points = scan_at(rng, truth, end_wall=True)
    closer.consider(k, k * 6 * SECOND, points, estimate[:3, 3])
    found = _search_every_keyframe(closer, k, points, estimate, poses)
    assert found is not None
    i, T_i_k, _ = found
    assert i == 0  # the nearest keyframe old enough and far enough back along the path
    T_closed = poses[i] @ T_i_k
    assert np.linalg.norm(T_closed[:3, 3] - truth[:3, 3]) < 0.03
