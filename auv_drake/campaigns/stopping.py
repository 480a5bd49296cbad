"""Stopping cleanly: Ctrl-C and SIGTERM, and output whose reader went away.

:func:`handled` (every ``auv-drake`` command runs in it, ``run`` as well as ``sweep``) makes
SIGTERM stop the command as Ctrl-C (SIGINT) does, by raising ``KeyboardInterrupt`` in the main
thread, once: a further SIGINT or SIGTERM while the command stops is ignored, so that the cleanup
(recording what finished, writing its tables and files) is not cut short. :func:`received` tells
which signal came first (the exit status: 130 for SIGINT, 143 for SIGTERM).

:func:`held` is a block in which the first signal waits until the block ends (a write that must
finish whole); :func:`blocked` blocks both signals in the calling thread, so that a child process
started in it starts with them blocked (a pool worker then ignores them: :func:`ignore_in_worker`).

:func:`broken_pipes_guarded` wraps ``sys.stdout`` and ``sys.stderr`` so that a write to a pipe
whose reader is gone (``auv-drake sweep ... 2>&1 | head``) is dropped instead of raising: the work
goes on without its progress lines.
"""

import contextlib
import errno
import os
import signal
import sys
import threading

#: The signals that stop a command.
SIGNALS = (signal.SIGINT, signal.SIGTERM)

_state = {"signal": None, "holding": 0, "pending": False, "installed": False}


def _on_signal(signum, frame):
    if _state["signal"] is not None:
        return  # Already stopping.
    _state["signal"] = signum
    if _state["holding"]:
        _state["pending"] = True
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def handled():
    """Handle SIGINT and SIGTERM as the module doc says for the block (main thread only; else a
    plain block). At its end the previous handlers come back, unless a signal came: the process
    is stopping, and both are ignored from then on (SIG_IGN, which the interpreter's
    finalization keeps, where it resets a Python handler to the default)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    # A signal the command was started ignoring (a background job of a script) stays ignored.
    previous = {number: signal.getsignal(number) for number in SIGNALS}
    for number, handler in previous.items():
        if handler is not signal.SIG_IGN:
            signal.signal(number, _on_signal)
    _state.update(signal=None, holding=0, pending=False, installed=True)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler if _state["signal"] is None else signal.SIG_IGN)
        _state["installed"] = False


def received():
    """The first stopping signal received in :func:`handled` (a ``signal.Signals``), or None."""
    return None if _state["signal"] is None else signal.Signals(_state["signal"])


def raise_if_received() -> None:
    """Raise ``KeyboardInterrupt`` if a stopping signal came whose ``KeyboardInterrupt`` was lost:
    one raised while a module was imported can be swallowed (Python reports it as "Exception
    ignored" and goes on), and a further signal is ignored, so the command looks here at its
    next step instead."""
    if _state["signal"] is not None and not _state["holding"]:
        raise KeyboardInterrupt


def stopped_by() -> str:
    """"interrupted", or "terminated (SIGTERM)" when SIGTERM came first: how a stopped command's
    last line begins."""
    return "terminated (SIGTERM)" if _state["signal"] == signal.SIGTERM else "interrupted"


def exit_status(default: int = 130) -> int:
    """128 + the first signal's number (130 Ctrl-C, 143 SIGTERM); ``default`` if none came (a
    ``KeyboardInterrupt`` raised otherwise)."""
    number = _state["signal"]
    return 128 + int(number) if number is not None else default


@contextlib.contextmanager
def held(reraise: bool = True):
    """A block in which SIGINT and SIGTERM wait: the first one raises ``KeyboardInterrupt`` when
    the block ends (if ``reraise``; else it is only remembered, see :func:`received`). Outside
    :func:`handled`, SIGINT alone is held (unless it is ignored; the process's SIGTERM is left
    alone); outside the main thread, nothing is."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = None
    if not _state["installed"] and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        previous = signal.signal(signal.SIGINT, _on_signal)
    _state["holding"] += 1
    try:
        yield
    finally:
        _state["holding"] -= 1
        pending = _state["pending"] and not _state["holding"]
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
            _state["signal"] = None  # Only this block's.
        if pending:
            _state["pending"] = False
            if reraise:
                raise KeyboardInterrupt


@contextlib.contextmanager
def blocked():
    """SIGINT and SIGTERM blocked in this thread for the block (a signal that comes is delivered
    when it ends); a process started in it inherits the blocked mask."""
    before = signal.pthread_sigmask(signal.SIG_BLOCK, SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def ignore_in_worker() -> None:
    """In a worker process its parent stops: ignore SIGINT and SIGTERM (a Ctrl-C reaches the
    whole process group; the parent handles it and ends its workers), then unblock them (a worker
    started under :func:`blocked` starts with them blocked, so none slips in before this)."""
    for number in SIGNALS:
        signal.signal(number, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, SIGNALS)


class _PipeGuard:
    """A text stream whose writes are dropped once its reader is gone (EPIPE); the file
    descriptor is then pointed at /dev/null so that the interpreter's last flush is quiet."""

    def __init__(self, stream):
        self._stream = stream
        self.broken = False

    def _broke(self):
        self.broken = True
        try:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, self._stream.fileno())
            os.close(null)
        except (OSError, ValueError, AttributeError):
            pass

    def write(self, text):
        if not self.broken:
            try:
                return self._stream.write(text)
            except OSError as error:  # BrokenPipeError is EPIPE.
                if error.errno != errno.EPIPE:
                    raise
                self._broke()
        return len(text)

    def flush(self):
        if not self.broken:
            try:
                self._stream.flush()
            except OSError as error:
                if error.errno != errno.EPIPE:
                    raise
                self._broke()

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def broken_pipes_guarded():
    """``sys.stdout`` and ``sys.stderr`` in :class:`_PipeGuard` for the block; a guard whose pipe
    broke stays (the interpreter's last flush must be quiet too)."""
    guards = {}
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, _PipeGuard):
            guards[name] = _PipeGuard(stream)
            setattr(sys, name, guards[name])
    try:
        yield
    finally:
        for name, guard in guards.items():
            if getattr(sys, name) is guard and not guard.broken:
                setattr(sys, name, guard._stream)


def guard_broken_pipes() -> None:
    """Wrap ``sys.stdout`` and ``sys.stderr`` in :class:`_PipeGuard` for good (a worker
    process)."""
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, _PipeGuard):
            setattr(sys, name, _PipeGuard(stream))
