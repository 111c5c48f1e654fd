"""The back end's error: anything the factor graph refuses (bad input, an ill-posed system) is one of these."""

from __future__ import annotations

from pierlio.core.errors import PierlioError


class FusionError(PierlioError):
    """The estimator's back end was given something it cannot use, or its linear system became indeterminate.

    When ``Smoother.update`` raises it, the smoother is left as it was after the last successful update
    (the pending additions are dropped), so the caller can carry on.
    """
