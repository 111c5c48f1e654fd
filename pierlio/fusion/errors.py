"""The back end's error: anything the factor graph refuses (bad input, an ill-posed system) is one of these."""

from __future__ import annotations

import re

from pierlio.core.errors import PierlioError

_SYMBOL = re.compile(r"Symbol: ([a-z])(\d+)")
_NAMES = {"x": "the pose of keyframe", "v": "the velocity of keyframe", "b": "the IMU bias of keyframe"}


class FusionError(PierlioError):
    """The estimator's back end was given something it cannot use, or its linear system became indeterminate.

    When ``Smoother.update`` raises it, the smoother is left as it was after the last successful update
    (the pending additions are dropped), so the caller can carry on.
    """


def describe_gtsam_error(err: Exception) -> str:
    """GTSAM's multi-line exception text as one line, naming the variable in our terms when it names one."""
    text = " ".join(str(err).split())
    if "Indeterminant" not in text and "Indeterminate" not in text:
        return f"iSAM2 failed: {text[:200]}"
    match = _SYMBOL.search(text)
    near = "" if match is None else f" near {_variable(match.group(1), match.group(2))}"
    return f"the factor graph became indeterminate{near} (an under-constrained variable)"


def _variable(letter: str, index: str) -> str:
    if letter == "e":
        return "T_ENU_L"
    return f"{_NAMES[letter]} {index}" if letter in _NAMES else f"variable {letter}{index}"
