"""SIGINT and SIGTERM treated alike: as an `Interrupted` exception that the master turns into a committed,
incomplete result set; critical file operations run with both signals deferred.

Also the test-only phase pause (`COSIM_TEST_PAUSE_AT`), which lets the fault tests land a signal at a
named phase boundary every time.
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

HANDLED_SIGNALS = (signal.SIGINT, signal.SIGTERM)
EXIT_BASE = 128
"""A run ended by signal N exits with 128 + N (130 for SIGINT, 143 for SIGTERM), the shells' convention."""

PAUSE_VARIABLE = "COSIM_TEST_PAUSE_AT"
"""Test only: a comma-separated list of phase names (imports, lock, setup, steps, write) at which the run
prints `cosim: test pause at NAME (pid N)` to stderr and waits until a signal arrives (SIGUSR1 resumes it).
Never set it in normal use."""
PAUSE_LIMIT_S = 600.0


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; `signum` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        return EXIT_BASE + self.signum


class _State:
    signum: int | None = None      # the first signal received
    handled: bool = False          # the master has turned it into a result
    depth: int = 0                 # nesting of handle_signals()
    resumed: bool = False
    paused: set[str] = set()      # phases already paused at (test only)


_state = _State()


def _handler(signum: int, frame: FrameType | None) -> None:
    if _state.signum is None:
        _state.signum = signum
        raise Interrupted(signum)
    # a second signal while the partial result is being committed: ignored, so that the commit completes


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def handle_signals() -> Iterator[None]:
    """While inside, SIGINT and SIGTERM raise Interrupted (once; later ones are ignored). Main thread only;
    elsewhere (a worker thread) it does nothing. Restores the previous handlers on exit."""
    if not _main_thread():
        yield
        return
    previous = None
    if _state.depth == 0:
        previous = {s: signal.signal(s, _handler) for s in HANDLED_SIGNALS}
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1
        if previous is not None:
            for s, h in previous.items():
                signal.signal(s, h)
            _state.signum, _state.handled = None, False


def install_process_handlers() -> None:
    """For the command line: from the first line on, SIGTERM is handled like SIGINT (never reset)."""
    for s in HANDLED_SIGNALS:
        signal.signal(s, _handler)
    _state.depth += 1


def stop_raising() -> None:
    """From now on a signal is only recorded: the process is exiting and has nothing left to stop."""
    if _state.signum is None:
        _state.signum = 0


def pending() -> Interrupted | None:
    """The signal that arrived but has not reached the master (e.g. raised inside a C callback, where
    Python discards exceptions), as an exception to raise; None if there is none."""
    if _state.signum and not _state.handled:
        return Interrupted(_state.signum)
    return None


def mark_handled() -> None:
    _state.handled = True


@contextmanager
def deferred_signals() -> Iterator[None]:
    """SIGINT and SIGTERM blocked inside (delivered on exit): for file operations that must not be cut."""
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows: no signal masks
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def pause_point(phase: str) -> None:
    """Test only: wait here if `phase` is listed in COSIM_TEST_PAUSE_AT (see PAUSE_VARIABLE)."""
    wanted = os.environ.get(PAUSE_VARIABLE)
    # once per phase, and never after a signal: the partial result's own write passes the write pause again
    if (not wanted or phase not in wanted.split(",") or phase in _state.paused or _state.signum is not None
            or not _main_thread()):
        return
    _state.paused.add(phase)
    _state.resumed = False

    def resume(signum: int, frame: FrameType | None) -> None:
        _state.resumed = True

    previous = signal.signal(signal.SIGUSR1, resume)
    try:
        print(f"cosim: test pause at {phase} (pid {os.getpid()})", file=sys.stderr, flush=True)
        deadline = time.monotonic() + PAUSE_LIMIT_S
        while not _state.resumed and time.monotonic() < deadline:
            time.sleep(0.005)   # SIGINT / SIGTERM raise Interrupted out of the sleep
    finally:
        signal.signal(signal.SIGUSR1, previous)
