"""Holding SIGINT and SIGTERM where code must not be abandoned midway, and delivering them right after.

Two places need it: an FMU's call (a signal handler's exception inside an FMU's Python code would abandon that FMU
in the middle of a call) and the initialisation of a large extension module (a KeyboardInterrupt that lands while
matplotlib's ft2font initialises leaves an ImportError, then a fatal error of the interpreter at exit, measured).
"""

from __future__ import annotations

import importlib
import signal
import threading

__all__ = ["HeldInterrupt", "import_held", "pyplot"]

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
