"""The one ``progress=`` protocol of every long call: ``ballbot.scenario.run`` (simulated
seconds), ``ballbot.sweep`` / ``SweepPlan.run_local`` (rows) and ``ballbot.plan`` (SQP
iterations).

``progress`` is one of:

* ``None`` or ``False``: silent;
* a callable, called as ``progress(done, total)`` with ``done`` rising to ``total`` (the last
  call is ``(total, total)`` once the call completes);
* a tqdm-like object, anything with ``.update(n)`` (and optionally ``.total``), e.g.
  ``tqdm.tqdm(total=...)``: it gets ``update(done - last_done)``, so its updates sum to
  ``total``; a ``total`` attribute still ``None`` is set; it is left open for its owner to close;
* ``True``: a tqdm bar made here if ``tqdm`` is importable, else a line on ``sys.stderr`` (a
  Python write, so it shows in Jupyter) at most once a second and at the end.

The native loops call the reporter at a bounded rate (once a simulated second, once a row, once
an iteration) with the GIL; an exception it raises aborts the run and propagates.
"""

from __future__ import annotations

import sys
import time
from typing import Any, Callable, Optional, Union

ProgressArg = Union[None, bool, Callable[[Any, Any], Any], Any]


class _StderrLine:
    """``True`` without tqdm: a line on ``sys.stderr`` at most once a second, and at the end."""

    def __init__(self, desc: str, unit: str) -> None:
        self.desc, self.unit = desc, unit
        self.last = float("-inf")

    def __call__(self, done: Any, total: Any) -> None:
        now = time.monotonic()
        if now - self.last < 1.0 and done != total:
            return
        self.last = now
        if isinstance(done, float) or isinstance(total, float):
            text = f"{done:.1f} / {total:.1f}"
        else:
            text = f"{done} / {total}"
        print(f"{self.desc}: {text} {self.unit}".rstrip(), file=sys.stderr, flush=True)


class Reporter:
    """A normalised ``progress``: call it as ``reporter(done, total)``, then ``close(complete)``."""

    def __init__(self, call: Optional[Callable[[Any, Any], Any]], bar: Any, owns_bar: bool) -> None:
        self._call, self._bar, self._owns_bar = call, bar, owns_bar
        self._done: Any = 0
        self._total: Any = None

    def __call__(self, done: Any, total: Any) -> None:
        # Rows finish on several threads: a report older than the last one adds nothing.
        if done < self._done:
            return
        self._total = total
        if self._call is not None:
            self._call(done, total)
        if self._bar is not None:
            if getattr(self._bar, "total", 0) is None:
                self._bar.total = total
            step = done - self._done
            if step > 0:
                self._bar.update(step)
        self._done = done

    def close(self, complete: bool = True) -> None:
        """End of the call: a completed one reports ``(total, total)`` if it has not; a bar
        made here is closed."""
        try:
            if complete and self._total is not None and self._done != self._total:
                self(self._total, self._total)
        finally:
            if self._owns_bar and self._bar is not None:
                self._bar.close()


def reporter(progress: ProgressArg, desc: str = "", unit: str = "") -> Optional[Reporter]:
    """The :class:`Reporter` of a ``progress`` argument (see the module), or ``None`` for silence.
    ``desc`` and ``unit`` label a bar or line made for ``True``."""
    if progress is None or progress is False:
        return None
    if isinstance(progress, Reporter):
        return progress
    if progress is True:
        try:
            from tqdm.auto import tqdm  # type: ignore[import-not-found, import-untyped, unused-ignore]
        except ImportError:
            return Reporter(_StderrLine(desc, unit), None, False)
        return Reporter(None, tqdm(total=None, desc=desc, unit=unit or "it"), True)
    update = getattr(progress, "update", None)
    if callable(update):
        return Reporter(None, progress, False)
    if callable(progress):
        return Reporter(progress, None, False)
    raise TypeError(
        "progress must be None, a bool, a callable progress(done, total) or a tqdm-like object "
        f"with .update(n), got an object of type {type(progress).__name__}"
    )
