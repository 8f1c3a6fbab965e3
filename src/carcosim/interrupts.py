"""Holding SIGINT and SIGTERM where code must not be abandoned midway, and delivering them right after.

Three places need it: an FMU's call (a signal handler's exception inside an FMU's Python code would abandon that
FMU in the middle of a call), the initialisation of a large extension module (a KeyboardInterrupt that lands while
matplotlib's ft2font initialises leaves an ImportError, then a fatal error of the interpreter at exit, measured),
and the start of a child process (:func:`starting_children`: a Ctrl-C reaches the terminal's whole process group,
and a child still starting up would print a traceback, measured on sweep workers).
"""

from __future__ import annotations

import importlib
import signal
import threading

__all__ = ["HeldInterrupt", "import_held", "pyplot", "starting_children", "child_started"]

_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class HeldInterrupt:
    """Hold SIGINT and SIGTERM while the FMUs are loaded and running; deliver them between FMI calls.

    A signal handler's exception raised inside an FMU's Python code would abandon that FMU in the middle of a call
    (pythonfmu's wrapper even made it fmi2Fatal). In the main thread, an execution therefore only notes a signal
    during its FMU calls, and :meth:`deliver` hands it to the handler it replaced (Python's default raises
    KeyboardInterrupt, carcosim's CLI raises :class:`~carcosim.errors.Terminated` for SIGTERM) at a point where
    no FMU is running: between instantiations, after initialization and between chunks of steps. Nested holds
    hand the signal to the outermost one.
    """

    def __enter__(self):
        self.pending = None
        self.previous = {}
        # only the main thread may set handlers; None: a handler installed outside Python, left alone
        if threading.current_thread() is threading.main_thread():
            for signum in _HELD_SIGNALS:
                if signal.getsignal(signum) is not None:
                    self.previous[signum] = signal.signal(signum, self._note)
        return self

    def _note(self, signum, _frame):
        if self.pending is None:
            self.pending = signum

    def deliver(self):
        signum, self.pending = self.pending, None
        if signum is None or signum not in self.previous:
            return
        signal.signal(signum, self.previous[signum])
        try:
            signal.raise_signal(signum)  # the previous handler runs now (raises, ignores or terminates)
        finally:
            signal.signal(signum, self._note)

    def __exit__(self, *_exc):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        if self.pending is not None and self.pending in self.previous:  # arrived after the last delivery
            signal.raise_signal(self.pending)
        return False


def import_held(name: str):
    """``importlib.import_module(name)`` with SIGINT and SIGTERM held until it is done."""
    with HeldInterrupt():
        return importlib.import_module(name)


def pyplot():
    """matplotlib.pyplot on the Agg backend (files, no display), imported with the signals held."""
    with HeldInterrupt():
        matplotlib = importlib.import_module("matplotlib")
        matplotlib.use("Agg")
        return importlib.import_module("matplotlib.pyplot")


class starting_children(HeldInterrupt):
    """:class:`HeldInterrupt`, and SIGINT and SIGTERM blocked in the calling thread's signal mask, while child
    processes are forked or spawned: a child inherits the mask, so a signal to the process group (a Ctrl-C in the
    terminal) waits in it until :func:`child_started`, called once the child has set its own handlers; one that
    the child ignores is then discarded. The parent's signals are delivered when the block ends."""

    def __enter__(self):
        super().__enter__()
        self.mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS) if hasattr(signal, "pthread_sigmask") \
            else None
        return self

    def __exit__(self, *exc):
        if self.mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.mask)
        return super().__exit__(*exc)


def child_started() -> None:
    """In a child started under :class:`starting_children`, once its handlers are set: unblock SIGINT and SIGTERM."""
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD_SIGNALS)
