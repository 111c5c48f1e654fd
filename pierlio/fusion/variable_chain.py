"""A chain of helper variables beside the states' chain (water levels, map frames), kept in step with the
smoother's batches: what is handed out in a batch the smoother then drops must never have existed."""

from __future__ import annotations


class VariableChain:
    """The newest link (its state index and time) and what it was before the pending batch."""

    def __init__(self) -> None:
        self._last: tuple[int, int] | None = None  # (k, t_ns) of the newest variable handed out
        self._before_batch: list[object] = []  # the chain's _snapshot() before the pending batch

    @property
    def current(self) -> int | None:
        """The newest variable's key index (the state it began at); None before the first."""
        return None if self._last is None else self._last[0]

    def _snapshot(self) -> object:
        """What a dropped batch must restore (a subclass with more state extends both)."""
        return self._last

    def _restore(self, snapshot: object) -> None:
        assert snapshot is None or isinstance(snapshot, tuple)
        self._last = snapshot

    def _begin(self) -> None:
        """Called at the start of every hand-out: remembers the chain's state before the pending batch."""
        if not self._before_batch:
            self._before_batch.append(self._snapshot())

    def committed(self) -> None:
        """The smoother took the last batch: the variables handed out are variables now."""
        self._before_batch.clear()

    def rollback(self) -> None:
        """The smoother dropped the last batch: the variables handed out in it never existed."""
        if self._before_batch:
            self._restore(self._before_batch.pop())

    def reset(self) -> None:
        """Forget the chain (the smoother it lived in was restarted)."""
        self._last = None
        self._before_batch.clear()
