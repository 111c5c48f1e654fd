"""The sensor models' coloured noise: a first-order Gauss-Markov generator, its analytic Allan curve, and
the overlapping Allan deviation estimator that checks both.

It lives beside the sensor models rather than in ``benchmarks``: the IMU spec derives its Gauss-Markov
parameters from the analytic curve here, and sim must not import a higher layer. Benchmarks that
characterize a real IMU recording import the estimator from here.

Conventions: ``rate_hz`` is the sample rate of a rate-type signal (rad/s, m/s^2); tau is the averaging
time in seconds; white noise of density N (unit/sqrt(Hz)) has ADEV N / sqrt(tau).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar
from scipy.signal import lfilter

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class AllanDeviation:
    """ADEV at each averaging time; ``adev`` is (m,) for one channel or (m, k) for k channels."""

    tau_s: FloatArray
    adev: FloatArray

    def at(self, tau_s: float) -> FloatArray:
        """ADEV interpolated log-log at ``tau_s`` (one value per channel)."""
        log_tau = np.log(self.tau_s)
        log_adev = np.log(self.adev.reshape(len(self.tau_s), -1))
        columns = [np.interp(np.log(tau_s), log_tau, log_adev[:, j]) for j in range(log_adev.shape[1])]
        return np.exp(np.array(columns))


def cluster_sizes(n_samples: int, per_decade: int = 10) -> npt.NDArray[np.int64]:
    """Log-spaced cluster sizes m (samples per average) from 1 to the largest with two clusters to compare."""
    m_max = (n_samples - 1) // 2
    if m_max < 1:
        raise ValueError(f"Allan deviation needs at least 3 samples, got {n_samples}")
    decades = np.log10(m_max)
    m = np.unique(np.round(np.logspace(0.0, decades, max(2, int(decades * per_decade) + 1))).astype(np.int64))
    return m[(m >= 1) & (m <= m_max)]


def overlapping_adev(samples: npt.ArrayLike, rate_hz: float, m: npt.NDArray[np.int64] | None = None) -> AllanDeviation:
    """The fully overlapping Allan deviation of rate samples (n,) or (n, k) taken at ``rate_hz``.

    From the integrated signal theta (a cumulative sum), each cluster size m gives
    AVAR = sum((theta[k+2m] - 2 theta[k+m] + theta[k])^2) / (2 tau^2 (N - 2m + 1)), tau = m / rate.
    The loop is over cluster sizes (tens), never over samples.
    """
    y = np.asarray(samples, dtype=np.float64)
    channels = y.reshape(len(y), -1)
    n = channels.shape[0]
    sizes = cluster_sizes(n) if m is None else np.asarray(m, dtype=np.int64)
    if sizes.size == 0 or sizes.min() < 1 or 2 * sizes.max() > n - 1:
        raise ValueError(f"cluster sizes must lie in [1, {(n - 1) // 2}] for {n} samples")
    theta = np.vstack((np.zeros((1, channels.shape[1])), np.cumsum(channels, axis=0) / rate_hz))
    adev = np.empty((sizes.size, channels.shape[1]))
    for i, size in enumerate(sizes):
        second_diff = theta[2 * size :] - 2.0 * theta[size:-size] + theta[: -2 * size]
        tau = size / rate_hz
        adev[i] = np.sqrt(np.mean(second_diff**2, axis=0) / (2.0 * tau**2))
    shaped = adev[:, 0] if y.ndim == 1 else adev
    return AllanDeviation(sizes / rate_hz, shaped)


def white_noise_adev(density: float, tau_s: npt.ArrayLike) -> FloatArray:
    """ADEV of white noise of ``density`` (unit/sqrt(Hz)): N / sqrt(tau)."""
    return np.asarray(density / np.sqrt(np.asarray(tau_s, dtype=np.float64)), dtype=np.float64)


def gauss_markov_adev(sigma: float, corr_time_s: float, tau_s: npt.ArrayLike) -> FloatArray:
    """ADEV of a stationary first-order Gauss-Markov process (std ``sigma``, correlation time T).

    AVAR = (2 sigma^2 T / tau) (1 - T / (2 tau) (3 - 4 exp(-tau/T) + exp(-2 tau/T))): a random walk
    (rising as sqrt(tau)) well below T, white noise (falling as 1/sqrt(tau)) well above, a hump between.
    """
    x = np.asarray(tau_s, dtype=np.float64) / corr_time_s
    # Below x ~ 1e-4 the bracket cancels catastrophically; its series there is x^2/3 - x^3/4.
    bracket = np.where(x < 1e-4, x**2 / 3.0 - x**3 / 4.0, 1.0 - (3.0 - 4.0 * np.exp(-x) + np.exp(-2.0 * x)) / (2.0 * x))
    return np.asarray(sigma * np.sqrt(2.0 / x * bracket), dtype=np.float64)


@functools.cache
def gauss_markov_peak() -> tuple[float, float]:
    """Where a Gauss-Markov ADEV peaks and how high: (tau_peak / T, adev_peak / sigma), about (1.89, 0.617)."""
    result = minimize_scalar(
        lambda log_x: -float(gauss_markov_adev(1.0, 1.0, np.exp(log_x))), bounds=(-3.0, 3.0), method="bounded"
    )
    x_peak = float(np.exp(result.x))
    return x_peak, float(gauss_markov_adev(1.0, 1.0, x_peak))


class GaussMarkov:
    """A k-channel first-order Gauss-Markov process sampled every ``dt_s``, stateful across calls.

    Exact discretization: x[k+1] = phi x[k] + w[k], phi = exp(-dt/T), w ~ N(0, sigma^2 (1 - phi^2)), started
    from the stationary distribution. The recursion runs in ``lfilter`` (C), never a Python loop. Drawing n1
    then n2 samples gives bit for bit the n1 + n2 of one call, since ``rng`` is used by nothing else.
    """

    def __init__(self, sigma: float, corr_time_s: float, dt_s: float, channels: int, rng: np.random.Generator):
        self._phi = float(np.exp(-dt_s / corr_time_s))
        self._drive_sigma = sigma * float(np.sqrt(1.0 - self._phi**2))
        self._rng = rng
        self._state = sigma * rng.standard_normal(channels)

    def next(self, n: int) -> FloatArray:
        """The next n samples, (n, channels)."""
        drive = self._drive_sigma * self._rng.standard_normal((n, self._state.size))
        if n == 0:
            return drive
        out, _ = lfilter([1.0], [1.0, -self._phi], drive, axis=0, zi=self._phi * self._state[None, :])
        self._state = out[-1].copy()
        return np.asarray(out, dtype=np.float64)
