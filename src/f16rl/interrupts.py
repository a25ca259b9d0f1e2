"""Ctrl-C and SIGTERM as one clean interrupt that is never lost.

Python's default SIGINT handling raises ``KeyboardInterrupt`` wherever the main thread is; if
that is inside a ``__del__`` method, a weakref finalizer or a ``gc.callbacks`` hook (code that
runs during garbage collection, e.g. ``tqdm.__del__`` of a finished stage's progress bar), the
interpreter reports "Exception ignored in ..." and drops it: the run went on and finished with
exit status 0. SIGTERM (``timeout``, ``kill``, a batch scheduler) was not handled at all: the
process died mid-write and left a truncated log with no hint how to resume.

:func:`handling` installs one handler for both signals that (1) records the signal in a flag and
(2) raises :class:`Interrupted` (a ``KeyboardInterrupt``) at once, unless the main thread is inside
a :func:`deferred` region (a log or stage write that should not be cut in half), where it is
raised when the region ends. :func:`check` raises it again at the safe points (between stages and
kernel batches), so an interrupt swallowed by a finalizer is raised there. The CLI exits with
``128 + signal number``: 130 for SIGINT (Ctrl-C), 143 for SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from typing import Iterator

#: the signals handled as an interrupt
SIGNALS = (signal.SIGINT, signal.SIGTERM)

_pending: int | None = None  # the first signal received since handling() started
_defer_depth = 0


class Interrupted(KeyboardInterrupt):
    """A SIGINT or SIGTERM: ``signum`` says which; ``exit_status`` is 128 + signum."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def exit_status(exc: BaseException) -> int:
    """130 for a plain KeyboardInterrupt (SIGINT), 128 + signum for :class:`Interrupted`."""
    return exc.exit_status if isinstance(exc, Interrupted) else 128 + signal.SIGINT


def pending() -> int | None:
    """The signal received (and not yet handled by the end of :func:`handling`), or None."""
    return _pending


def clear() -> None:
    """The pending interrupt has been handled (reported, exit status chosen): forget it."""
    global _pending
    _pending = None


def _handler(signum, frame) -> None:
    global _pending
    if _pending is None:
        _pending = int(signum)
    if _defer_depth == 0:
        raise Interrupted(_pending)


def request(signum: int = signal.SIGINT) -> None:
    """Record an interrupt from any thread, e.g. a watcher of a stop request (a Dask task of
    ``f16rl paper --seeds`` runs in a worker thread that receives no signals): nothing is
    raised here; the thread doing the work raises it at its next safe point (:func:`check`)."""
    global _pending
    if _pending is None:
        _pending = int(signum)


def check() -> None:
    """A safe point: raise the pending interrupt, if any (also one a finalizer swallowed)."""
    if _pending is not None and _defer_depth == 0:
        raise Interrupted(_pending)


@contextmanager
def deferred() -> Iterator[None]:
    """A region an interrupt must not cut: a signal inside it is raised when it ends."""
    global _defer_depth
    _defer_depth += 1
    try:
        yield
    finally:
        _defer_depth -= 1
    check()


@contextmanager
def handling() -> Iterator[None]:
    """Handle SIGINT and SIGTERM as :class:`Interrupted` while the block runs (main thread
    only; elsewhere a no-op); the previous handlers are restored after it."""
    global _pending, _defer_depth
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    _pending, _defer_depth = None, 0
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        _pending, _defer_depth = None, 0
