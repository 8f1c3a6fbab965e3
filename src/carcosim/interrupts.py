"""SIGINT and SIGTERM in carcosim: one handler, one state, and the rules of both, all here.

A command stops at any moment on Ctrl-C or SIGTERM: it unwinds through its clean-up (rows so far kept as
results.incomplete.csv, temporary files removed, workers stopped), exits 130 or 143, and never leaves a traceback,
a false result or a running child. Everything below serves that.

The states of a process (``_state.phase``)
------------------------------------------
- **outside** a command (a library user's process): the process keeps its own handlers; carcosim touches them only
  while it holds the signals (below), and puts them back after.
- **running**: :func:`run_command` (entered once, by ``carcosim.cli.main``) has installed :func:`_handler`. The
  first signal is raised in the main thread where it is: :class:`~carcosim.errors.Interrupted` for SIGINT,
  :class:`~carcosim.errors.Terminated` for SIGTERM, both KeyboardInterrupt subclasses, so every ``except
  KeyboardInterrupt`` clean-up runs. (Subclasses, not KeyboardInterrupt itself: CPython marks the process as ended
  by an unhandled Ctrl-C when exactly KeyboardInterrupt leaves an ``exec``/``eval`` of a string, as when a signal
  lands while an import makes a dataclass, or leaves ``python -m``'s module, and at exit then kills itself with
  SIGINT whatever status the command returned.)
- **unwinding**: a stop was raised; further signals are dropped, so no clean-up is cut short.
- **finished**: the command has returned, or has said its result complete (:func:`result_complete`, at the end
  of ``carcosim.io.results.failed_if_interrupted``, once its folder holds a finished run); a late signal no
  longer changes its outcome. Its handlers go back (or, as the process exits, the signals are ignored).

Held sections (:class:`HeldInterrupt`, nested), in any phase
------------------------------------------------------------
Where code must not be abandoned midway (an FMU's call: a handler's exception inside an FMU's Python code would
abandon the FMU mid-call; the initialisation of a large extension module: a KeyboardInterrupt inside matplotlib's
ft2font left an ImportError, then a fatal error at exit; a folder's removal), the main thread's first signal is only
noted, and delivered when the outermost hold ends or at its :meth:`~HeldInterrupt.deliver`, between FMI calls:
raised as above in a command, else handed to the handler the hold found (Python's raises KeyboardInterrupt).

Children
--------
A child is started under :class:`starting_children`: a hold, plus SIGINT and SIGTERM blocked in the thread's mask,
which the child inherits, so a Ctrl-C to the process group waits in a child still starting up (it would print a
traceback) until the child calls :func:`set_up_child` first thing: its dispositions as the parent chose (ignored:
the parent stops it; default: it dies), dying with its parent on Linux (PR_SET_PDEATHSIG), then unblocked.

An exit() from C code
---------------------
An FMU's library may call C's ``exit()`` (say, ``exit(0)`` inside fmi2DoStep): the process would end with the status
it was given, 0 included, skipping Python's clean-up, beside a folder with no result. While a command runs with an
FMU loaded, :func:`arm_exit_guard` has the step kernel's exit handler call :func:`_exited_from_c` instead: the
command's abandon handlers run (:func:`abandoned_with`: the run folder marked failed), the message says what ended
it, the process's exit handlers run (temporary files), and it ends with status 1, a failed simulation. Without the
step kernel there is no guard.

A signal that lands in a finalizer (a ``__del__``, a weakref callback) would have its exception swallowed by Python
("Exception ignored in ..."): while a command runs, :func:`_swallowed` sends that signal again, from a timer, to the
main thread. One that lands in an extension module's import of numpy's C API (``import_array``) is printed there
by ``PyErr_Print`` and turned into an ImportError (seen in CI: a bare traceback of ``_lock_unlock_module``): while
a command unwinds, :func:`_excepthook` prints nothing for the stop (the command says "interrupted" or
"terminated"), and :func:`run_command` ends the command as the signal asked. Only the main thread runs Python's
signal handlers and may set them: in other threads a hold does nothing.
"""

from __future__ import annotations

import functools
import importlib
import os
import signal
import sys
import threading
from typing import Callable

from .errors import Interrupted, Terminated

__all__ = ["HeldInterrupt", "abandoned_with", "arm_exit_guard", "import_held", "multiprocessing_parent", "pyplot",
           "run_command", "set_up_child", "starting_children", "WARDEN_SIGNALS", "hold_for_warden",
           "release_in_worker", "take_signal", "end_by_signal"]

_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}  # a command stopped by the signal exits with these
PR_SET_PDEATHSIG = 1  # linux/prctl.h


class _State:
    """The process's signal state (the module docstring says what each phase means)."""

    def __init__(self):
        self.phase = "outside"  # outside | running | unwinding | finished
        self.signum: int | None = None  # the signal the command's stop raised
        self.holds = 0  # nesting depth of the main thread's held sections
        self.pending: int | None = None  # the first signal noted during them
        self.found: dict = {}  # outside a command: the handlers the outermost hold replaced
        self.abandon: list = []  # the running command's abandon handlers (abandoned_with), innermost last
        self.disarm: Callable[[], None] | None = None  # the armed exit guard's disarm (arm_exit_guard)


_state = _State()


def _handler(signum, _frame):
    """The one handler: note the signal while held, else stop the command."""
    if _state.holds:
        if _state.pending is None:
            _state.pending = signum
        return
    _stop(signum)


def _stop(signum: int) -> None:
    """Raise the command's stop, once (in the phase 'running' only)."""
    if _state.phase != "running":
        return
    _state.phase, _state.signum = "unwinding", signum
    raise Terminated() if signum == signal.SIGTERM else Interrupted()


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


class HeldInterrupt:
    """Hold SIGINT and SIGTERM in the main thread for the ``with`` block; deliver the first one noted when the
    outermost hold ends, or earlier at :meth:`deliver` (the module docstring says where, and what delivery does)."""

    def __enter__(self):
        self._counted = _in_main_thread()
        if self._counted:
            if _state.holds == 0:
                _state.pending = None
                if _state.phase == "outside":  # a command has the handler installed already
                    _state.found = {}
                    for signum in _HELD_SIGNALS:
                        if signal.getsignal(signum) is not None:  # None: a handler from outside Python, kept
                            _state.found[signum] = signal.signal(signum, _handler)
            _state.holds += 1
        return self

    def deliver(self) -> None:
        """Deliver the signal noted so far now (the outermost hold only; an inner one leaves it to the outer)."""
        if not self._counted or _state.holds != 1:
            return
        signum, _state.pending = _state.pending, None
        if signum is None:
            return
        if _state.phase != "outside":
            _stop(signum)
        elif signum in _state.found:
            signal.signal(signum, _state.found[signum])
            try:
                signal.raise_signal(signum)  # the handler found runs now (raises, ignores or terminates)
            finally:
                signal.signal(signum, _handler)

    def __exit__(self, *_exc):
        if not self._counted:
            return False
        _state.holds -= 1
        if _state.holds:
            return False
        signum, _state.pending = _state.pending, None
        if _state.phase != "outside":
            if signum is not None:
                _stop(signum)
            return False
        found, _state.found = _state.found, {}
        for s, handler in found.items():
            signal.signal(s, handler)
        if signum is not None and signum in found:  # arrived after the last delivery
            signal.raise_signal(signum)
        return False


class starting_children(HeldInterrupt):
    """:class:`HeldInterrupt`, and SIGINT and SIGTERM blocked in the calling thread's signal mask, while child
    processes are forked or spawned (they inherit the mask, and unblock it in :func:`set_up_child`). The parent's
    signals are delivered when the block ends."""

    def __enter__(self):
        super().__enter__()
        self.mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS) if hasattr(signal, "pthread_sigmask") \
            else None
        return self

    def __exit__(self, *exc):
        if self.mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.mask)
        return super().__exit__(*exc)


def set_up_child(dispositions: dict, parent: int | None) -> None:
    """First thing in a child process started under :class:`starting_children`: set its SIGINT and SIGTERM
    dispositions, have it die with ``parent`` (its pid; None: not asked), then unblock the signals (one that came
    meanwhile and is ignored is discarded; one left at its default ends the child now, silently).

    Parameters
    ----------
    dispositions : dict
        ``{signal number: signal.SIG_IGN or signal.SIG_DFL}``; signals not named keep their handler.
    parent : int or None
        The parent's pid. On Linux the kernel then kills this process when that one ends; if it has ended
        already (before this call), the child exits at once with status 1.
    """
    global _state
    _state = _State()  # a forked child inherits its parent's state, and runs no command of its own
    if _in_main_thread():
        for signum, disposition in dispositions.items():
            signal.signal(signum, disposition)
    if parent is not None:
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except (OSError, AttributeError):  # not Linux: the parent's clean-up still stops its children
            pass
        if os.getppid() != parent:  # the parent died before the line above
            os._exit(1)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, _HELD_SIGNALS)


# the signals a warden (carcosim.fmu.isolation) takes for its worker: those whose default ends a process, and
# SIGCHLD (its worker ended)
WARDEN_SIGNALS = (signal.SIGHUP, signal.SIGINT, signal.SIGQUIT, signal.SIGTERM, signal.SIGUSR1, signal.SIGUSR2,
                  signal.SIGALRM, signal.SIGPIPE, signal.SIGCHLD)


def hold_for_warden() -> None:
    """In a single-threaded child about to fork into a warden and a worker: block :data:`WARDEN_SIGNALS` (the
    warden takes them with :func:`take_signal`; the worker releases them with :func:`release_in_worker`)."""
    signal.pthread_sigmask(signal.SIG_BLOCK, WARDEN_SIGNALS)


def release_in_worker() -> None:
    """In the worker, just forked: unblock :data:`WARDEN_SIGNALS` again."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, WARDEN_SIGNALS)


def take_signal(timeout: float):
    """In the warden: the next of :data:`WARDEN_SIGNALS` sent to it (a ``struct_siginfo``: ``si_signo``,
    ``si_pid``), or None after ``timeout`` seconds.

    Parameters
    ----------
    timeout : float
        Seconds to wait.

    Returns
    -------
    signal.struct_siginfo or None
    """
    try:
        return signal.sigtimedwait(WARDEN_SIGNALS, timeout)
    except InterruptedError:
        return None


def end_by_signal(signum: int) -> None:
    """End this process killed by ``signum``, as its worker was (no core file: the worker's crash is its parent's to
    report). Never returns."""
    import resource

    try:
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        signal.signal(signum, signal.SIG_DFL)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, (signum,))
        os.kill(os.getpid(), signum)
    finally:
        os._exit(128 + signum)


def result_complete() -> None:
    """Say that the running command's result is complete (its folder holds a finished run): from here a signal no
    longer stops the command, as once it has returned (phase 'finished'), so its exit status agrees with its folder.

    Without it, a stop landing after the last file was written (while the folder's lock was released, or the
    command returned) ended the command with 130 or 143 beside a folder that looks finished. A stop before it
    unwinds as ever, and the folder is marked failed. Outside a command, or in another thread, it does nothing.
    """
    if _in_main_thread() and _state.phase == "running":
        _state.phase = "finished"


def multiprocessing_parent() -> int | None:
    """The pid of this multiprocessing child's parent (None in a process multiprocessing did not start)."""
    import multiprocessing

    parent = multiprocessing.parent_process()
    return parent.pid if parent is not None else None


def run_command(body: Callable[[], int], process_exits: bool, say_stopped: Callable[[int], None]) -> int:
    """Run ``body`` (a command; returns its exit status) in the phases 'running' to 'finished'; return its
    status, or the signal's (:data:`STATUS`) when the stop was raised outside the body's own handling.

    Parameters
    ----------
    body : callable
        The command; it handles its own KeyboardInterrupt (and says so) where it can.
    process_exits : bool
        The process exits after this: the signals are then ignored instead of given back their handlers.
    say_stopped : callable
        Called with the signal number when a stop that an extension module turned into another exception (numpy's
        import turned a SIGTERM into an ImportError, seen under load) ends the command: the outcome is still the
        signal's.

    Returns
    -------
    int
        The exit status.
    """
    if not _in_main_thread():  # handlers can be set in the main thread only: the command runs unguarded
        return body()
    status = STATUS[signal.SIGINT]
    hook, excepthook = sys.unraisablehook, sys.excepthook
    previous: dict = {}
    _state.phase, _state.signum = "running", None
    try:
        sys.unraisablehook = functools.partial(_swallowed, previous=hook)
        sys.excepthook = functools.partial(_excepthook, previous=excepthook)
        previous = {s: signal.signal(s, _handler) for s in _HELD_SIGNALS}
        status = body()
        _state.phase = "finished"
    except KeyboardInterrupt as e:  # outside the body's own handling (argument parsing, start-up)
        status = STATUS[signal.SIGTERM] if isinstance(e, Terminated) else STATUS[signal.SIGINT]
    except Exception:
        if _state.signum is None:
            raise
        say_stopped(_state.signum)
        status = STATUS[_state.signum]
    finally:
        _state.phase = "finished"
        disarm = _state.disarm
        if disarm is not None:
            _state.disarm = None
            disarm()
        if previous:
            _restore(previous, ignore=process_exits)
        sys.unraisablehook, sys.excepthook = hook, excepthook
        _state.phase = "outside"
    return status


class abandoned_with:
    """``with abandoned_with(fn):`` while the block runs in a command, ``fn(reason)`` is called should the process be
    ended from under it (:func:`_exited_from_c`); ``reason`` says how. Nested blocks' handlers run innermost
    first. Outside a command, or in another thread, it does nothing."""

    def __init__(self, fn: Callable[[str], object]):
        self.fn, self.added = fn, False

    def __enter__(self):
        if _in_main_thread() and _state.phase == "running":
            _state.abandon.append(self.fn)
            self.added = True
        return self

    def __exit__(self, *_exc):
        if self.added and self.fn in _state.abandon:
            _state.abandon.remove(self.fn)
        return False


_EXIT_CALLBACK: list = []  # the ctypes callback the kernel's exit handler calls, kept alive while armed


def arm_exit_guard(register: Callable) -> None:
    """Arm the exit guard (the module's documentation) for the running command: ``register`` is the step kernel's
    ``carcosim_guard_exit`` (it takes the callback, or None to disarm). Called as an FMU's library is loaded;
    once per command; disarmed when the command ends. Outside a command, or in another thread, nothing is armed."""
    if not _in_main_thread() or _state.phase != "running" or _state.disarm is not None:
        return
    import ctypes

    if not _EXIT_CALLBACK:
        _EXIT_CALLBACK.append(ctypes.CFUNCTYPE(None, ctypes.c_int)(_exited_from_c))
    if register(ctypes.cast(_EXIT_CALLBACK[0], ctypes.c_void_p)) == 0:
        _state.disarm = functools.partial(register, None)


def _exited_from_c(status: int) -> None:
    """Called by the kernel's exit handler, in the thread that called exit(), with the Python lock (ctypes takes it):
    see the module's documentation. Never returns."""
    try:
        called = f"exit({status})" if status >= 0 else "exit()"
        reason = f"the process was ended by {called} from C code inside the command (an FMU's library, most likely)"
        for fn in list(reversed(_state.abandon)):  # (a handler may end its own block: a copy)
            try:
                fn(reason)
            except Exception:  # noqa: BLE001 - the next handler and the exit go on
                pass
        _state.abandon.clear()
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001 - a closed or broken stream
                pass
        try:
            os.write(2, f"carcosim: error: {reason}; the command did not finish\n".encode("utf-8", "replace"))
        except OSError:
            pass
        import atexit

        atexit._run_exitfuncs()  # the process's own clean-up (temporary files, extracted FMUs), as an exit runs it
    finally:
        os._exit(1)


def _swallowed(hook, previous):
    """``sys.unraisablehook`` while a command runs: a stop raised inside a finalizer, which Python swallows, is
    sent again a moment later, from a timer, to the main thread (a real signal: it also ends a blocking call
    there, a sleep or a wait for a worker's result). Anything else goes to ``previous``, the hook found."""
    if not isinstance(hook.exc_value, KeyboardInterrupt) or _state.phase != "unwinding":
        return previous(hook)
    signum = _state.signum
    _state.phase, _state.signum = "running", None  # that exception unwound nothing
    timer = threading.Timer(0.01, signal.pthread_kill, (threading.main_thread().ident, signum))
    timer.daemon = True
    timer.start()


def _excepthook(exc_type, exc_value, exc_tb, previous):
    """``sys.excepthook`` while a command runs. A command lets no exception escape, so what reaches this hook comes
    from C code that prints an error with ``PyErr_Print``, numpy's ``import_array`` among them: the command's own
    stop is not printed (the command ends as the signal asked, with its one line); anything else goes to
    ``previous``."""
    if isinstance(exc_value, KeyboardInterrupt) and _state.phase == "unwinding":
        return
    previous(exc_type, exc_value, exc_tb)


def _restore(previous: dict, ignore: bool) -> None:
    """Put the handlers back (or ignore the signals, as the process exits), the signals blocked meanwhile. A
    signal already on its way when they were blocked may reach a handler put back (Python's raises
    KeyboardInterrupt): the next round finishes the job."""
    masks = hasattr(signal, "pthread_sigmask")
    while True:
        try:
            if masks:
                signal.pthread_sigmask(signal.SIG_BLOCK, set(previous))
            for s, handler in previous.items():
                signal.signal(s, signal.SIG_IGN if ignore else handler)
            break
        except KeyboardInterrupt:
            continue
    if masks:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, set(previous))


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
