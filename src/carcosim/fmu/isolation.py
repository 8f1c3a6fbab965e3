"""Running code that calls an FMU we did not write in a child process that may crash, hang or eat memory.

:func:`run_isolated` starts a child, a fresh interpreter, that runs ``fn(marker, *args)`` with a memory limit and
its standard output and error going to a pipe the parent reads (their last part kept), while the parent waits at
most ``timeout`` seconds for the child to end; whatever the child left running in its process group goes with it.
The child says which FMI call it is in by writing to ``marker`` (a page of memory shared with the parent), so a
crash or a hang names the call and the simulation time it happened at. Whatever the child does, the parent gets
an :class:`Outcome`:

- ``result``: what ``fn`` returned (a JSON-able value), when it returned;
- ``error``: the Python exception that ended ``fn`` (``MemoryError`` included: the limit was reached);
- ``signal``: the signal that killed the child (SIGSEGV, SIGABRT, ...);
- ``hung``: the child did not finish within ``timeout`` and was killed;
- ``call``: the marker's last text; ``log``: the child's output, bounded; ``peak_rss``: its peak memory;
- ``lost_descriptor_in``: the call in which the code under test closed (or replaced) the child's answer pipe, a
  descriptor it never opened (the marker checks it before each call it announces; the answer is then not written
  into whatever file took the number), or "";
- ``signalled``: the signals the code under test sent its host process (``kill(getppid(), SIGTERM)``), each with
  the call it was in when the signal was taken: ``["SIGTERM (taken while it was in fmi2DoStep at t = 0.01 s)"]``.

The child forks first thing into a warden and a worker: the worker runs ``fn``, the warden waits for it, takes
every signal sent to it (those whose default would end it) and ends as the worker ended. The code under test's
parent is therefore the warden: a signal it sends its host reaches the warden, which notes it and carries on, never
the caller (which an FMU that signalled its parent used to stop, with no answer).

A signal to the parent (SIGINT, SIGTERM) while it waits kills the child at once and goes on unwinding the
parent, so ``carcosim validate`` stops within a fraction of a second even while an FMU hangs in a C call (the
Python handler of a process blocked inside a C call never runs; the parent only ever waits in ``select``). The
child dies with the parent (PR_SET_PDEATHSIG) should the parent itself be killed, and never runs the parent's
exit handlers (``os._exit``).

The child is started with ``posix_spawn`` of this interpreter (``sys.executable``, the parent's ``sys.path``), never
with a bare fork: the caller may have threads (an application's, a test runner's, a Dask worker's, OpenBLAS's), and
a forked copy of a threaded process can deadlock on a lock one of them held, in malloc or in the import system,
before it reaches the FMU. ``fn`` and its arguments go to the child pickled, through an anonymous file on its
standard input; ``fn`` must be importable by name. The start costs a fresh interpreter and the imports ``fn``
needs (benchmarks/run.py measures it against a fork), once per FMU and interface validated. The multiprocessing
start method of the Python in use does not enter into it.
"""

from __future__ import annotations

import faulthandler
import fcntl
import importlib
import json
import mmap
import os
import pickle
import resource
import select
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field

from ..interrupts import end_by_signal, hold_for_warden, release_in_worker, set_up_child, starting_children, take_signal

__all__ = ["Outcome", "Marker", "run_isolated", "MAX_LOG_BYTES", "DEFAULT_TIMEOUT", "DEFAULT_MEMORY", "LOST"]

MAX_LOG_BYTES = 64 << 10  # of an FMU's own output kept for the report (its last part beyond that)
MAX_RESULT_BYTES = 16 << 20  # the child's answer
DEFAULT_TIMEOUT = 60.0  # s, for one FMU's smoke run
DEFAULT_MEMORY = 2048  # MiB the child may allocate beyond what it had at the start
_MARKER_BYTES = 4096
_NOTES_AT = 2048  # the marker's page: the call first, from here the warden's notes
LOST = "[answer pipe lost] "  # the marker's text once the code under test closed the child's answer pipe


# the child's file descriptors: its task on standard input, its output on 1 and 2, then these
_ANSWER_FD, _MARKER_FD = 3, 4


def _anonymous_file(scratch) -> int:
    """A file descriptor of a file with no name (close-on-exec): memfd on Linux, else a removed file in
    ``scratch``."""
    if hasattr(os, "memfd_create"):
        return os.memfd_create("carcosim-isolation", os.MFD_CLOEXEC)
    fd, name = tempfile.mkstemp(dir=os.fspath(scratch))
    os.unlink(name)
    return fd


class Marker:
    """Where the child is: text written into memory shared with the parent (cheap enough for every FMI call): a
    page of a file with no name that both map, the child through the descriptor it inherits."""

    def __init__(self, scratch=None, fd: int | None = None):
        if fd is None:
            fd = _anonymous_file(scratch if scratch is not None else tempfile.gettempdir())
            os.ftruncate(fd, _MARKER_BYTES)
        self.fd = fd
        self.page = mmap.mmap(fd, _MARKER_BYTES)  # shared: what one process writes, the other reads
        self._watched: tuple | None = None  # (fd, device, inode) of the child's answer pipe
        self.lost = False  # the watched descriptor was closed or replaced: the text stays on the call that did it

    def watch(self, fd: int) -> None:
        """In the child: check before each announced call that ``fd`` is still the descriptor it is now."""
        st = os.fstat(fd)
        self._watched = (fd, st.st_dev, st.st_ino)

    def intact(self) -> bool:
        """Whether the watched descriptor is still the one :meth:`watch` saw (True when nothing is watched); the
        first time it is not, the marker's text becomes :data:`LOST` and the last call announced, for good."""
        if self.lost:
            return False
        if self._watched is not None:
            fd, dev, ino = self._watched
            try:
                st = os.fstat(fd)
                same = (st.st_dev, st.st_ino) == (dev, ino)
            except OSError:
                same = False
            if not same:
                self._write(LOST + self.read())
                self.lost = True
        return not self.lost

    def __call__(self, text: str) -> None:
        """Say which call the child is about to make (``"fmi2DoStep at t = 0.01 s"``)."""
        if self.intact():
            self._write(text)

    def _write(self, text: str) -> None:
        data = text.encode("utf-8", "replace")[: _NOTES_AT - 2]
        self.page[0:len(data) + 1] = data + b"\0"

    def read(self) -> str:
        """The last text written."""
        raw = self.page[:_NOTES_AT]
        return raw[: raw.find(b"\0") if b"\0" in raw else len(raw)].decode("utf-8", "replace")

    def note(self, text: str) -> None:
        """In the warden: add a line to the notes (the second half of the page; what does not fit is left out)."""
        notes = self.notes()
        if text in notes:
            return
        data = "\n".join(notes + [text]).encode("utf-8", "replace")[: _MARKER_BYTES - _NOTES_AT - 1]
        self.page[_NOTES_AT:_NOTES_AT + len(data) + 1] = data + b"\0"

    def notes(self) -> list:
        """The warden's notes, one a line."""
        raw = self.page[_NOTES_AT:]
        text = raw[: raw.find(b"\0") if b"\0" in raw else len(raw)].decode("utf-8", "replace")
        return text.splitlines()

    def close(self) -> None:
        self.page.close()
        os.close(self.fd)


@dataclass
class Outcome:
    """How an isolated call ended; see the module's documentation."""

    result: object = None
    error: str | None = None
    signal: str | None = None
    hung: bool = False
    call: str = ""
    log: list = field(default_factory=list)
    peak_rss: int = 0  # bytes
    wall_time: float = 0.0
    memory_limit: int = 0  # bytes beyond the child's start, 0: none
    lost_descriptor_in: str = ""  # the call that closed or replaced the child's answer pipe
    signalled: list = field(default_factory=list)  # the signals the code under test sent its host, with the call

    @property
    def ok(self) -> bool:
        """``fn`` returned."""
        return self.error is None and self.signal is None and not self.hung


def _vm_size() -> int:
    """This process's address space in bytes (0 where /proc is not there)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[0]) * mmap.PAGESIZE
    except (OSError, ValueError, IndexError):
        return 0


CAP_SYS_RESOURCE = 24  # linux/capability.h: what lets a process raise its hard limits


def _no_raising_limits() -> None:
    """Lose the power to raise a hard limit again: a process without CAP_SYS_RESOURCE cannot raise one, but one run
    as root has it, and an FMU could then lift the memory limit (``--memory 256`` let one take 700 MiB). Dropped
    from the effective, permitted and inheritable sets (capset); best effort where the call is refused or absent
    (not Linux). A limit on accidents, not a sandbox: code run as root that executes another program as root gets
    its capabilities back."""
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        return
    import ctypes

    class _Header(ctypes.Structure):
        _fields_ = [("version", ctypes.c_uint32), ("pid", ctypes.c_int)]

    class _Data(ctypes.Structure):
        _fields_ = [("effective", ctypes.c_uint32), ("permitted", ctypes.c_uint32), ("inheritable", ctypes.c_uint32)]

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        header, data = _Header(0x20080522, 0), (_Data * 2)()  # _LINUX_CAPABILITY_VERSION_3: two words of bits
        if libc.capget(ctypes.byref(header), data) != 0:
            return
        keep = ~(1 << CAP_SYS_RESOURCE) & 0xFFFFFFFF
        data[0].effective &= keep
        data[0].permitted &= keep
        data[0].inheritable &= keep
        libc.capset(ctypes.byref(header), data)
    except (OSError, AttributeError):
        pass


def _spawned() -> None:
    """The child, in the fresh interpreter :func:`run_isolated` started: its task from standard input, its answer
    to :data:`_ANSWER_FD`. It forks at once (one thread, nothing of the FMU's loaded yet) into the warden, which
    stays, and the worker, which runs the task: the code under test's parent is the warden, not the validator.
    Never returns (``os._exit``)."""
    status = 0
    try:
        with os.fdopen(0, "rb", closefd=False) as task_file:
            task = pickle.load(task_file)  # our own parent's task, through a file nobody else can name
        marker = Marker(fd=_MARKER_FD)
        set_up_child({signal.SIGINT: signal.SIG_DFL, signal.SIGTERM: signal.SIG_DFL}, parent=task["parent"])
        hold_for_warden()  # the warden takes them (take_signal)
        warden = os.getpid()
        worker = os.fork()
        if worker:
            _ward(worker, marker)  # never returns
        release_in_worker()
        marker.watch(_ANSWER_FD)  # an FMU that closes it (it never opened it) is named, its number never written to
        # the parent decides (its handlers could not run in C anyway); the worker dies with the warden
        set_up_child({signal.SIGINT: signal.SIG_DFL, signal.SIGTERM: signal.SIG_DFL}, parent=warden)
        faulthandler.disable()  # a crash of the FMU is the parent's to report; no Python stack dump of ours
        for name in task["imports"]:
            importlib.import_module(name)
        memory = task["memory"]
        if memory > 0:
            limit = _vm_size() + memory
            _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
            if hard != resource.RLIM_INFINITY:
                limit = min(limit, hard)
            _no_raising_limits()
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))  # the hard limit too: it cannot be raised
        try:
            answer = {"result": task["fn"](marker, *task["args"])}
        except MemoryError:
            answer = {"error": "MemoryError"}
        except BaseException as e:  # noqa: BLE001 - handed to the parent as the outcome
            answer = {"error": f"{type(e).__name__}: {e}"}
        data = json.dumps(answer, allow_nan=True).encode()
        view = memoryview(data) if marker.intact() else memoryview(b"")  # not into a file the FMU opened since
        while view:
            view = view[os.write(_ANSWER_FD, view[:1 << 16]):]
    except BaseException:  # noqa: BLE001 - nothing may escape the child
        status = 70
    finally:
        os._exit(status)


def _ward(worker: int, marker: Marker) -> None:
    """The warden: wait for the worker, take every signal sent to this process, and end as the worker ended (its
    exit status, or killed by its signal), so that the parent sees the worker's end as its child's.

    A signal from the worker, or from a process it started (its process group), is the code under test signalling
    its host: a note on the marker (``SIGTERM (taken while it was in fmi2DoStep at t = 0.01 s)``: the call the
    worker is in when the warden takes the signal, a moment after it was sent; on a busy machine a later call than
    the one that sent it), and nothing else happens. One from anyone else stops the warden and its worker as it
    would have stopped the child. Never returns."""
    group = os.getpgid(0)
    while True:
        info = take_signal(0.1)
        if info is not None and info.si_signo != signal.SIGCHLD:
            try:
                theirs = info.si_pid == worker or os.getpgid(info.si_pid) == group
            except OSError:  # the sender is gone already: a helper of the worker's that signalled and ended (no one
                theirs = True  # else knows the warden's pid but the validator, which sends it SIGKILL alone)
            if theirs:
                where = marker.read()
                name = signal.Signals(info.si_signo).name
                marker.note(f"{name} (taken while it was in {where})" if where else name)
            else:
                os.kill(worker, signal.SIGKILL)
                os.waitpid(worker, 0)
                end_by_signal(info.si_signo)
        done, status = os.waitpid(worker, os.WNOHANG)
        if done:
            if os.WIFSIGNALED(status):
                end_by_signal(os.WTERMSIG(status))
            os._exit(os.WEXITSTATUS(status) if os.WIFEXITED(status) else 70)


def _spawn(fn, args, marker: Marker, answer_fd: int, log_fd: int, memory: int, scratch, imports: tuple = ()) -> int:
    """Start the child (see the module's documentation), leader of a process group of its own; its pid."""
    task_fd = _anonymous_file(scratch)
    fds = [task_fd]
    try:
        with os.fdopen(os.dup(task_fd), "wb") as f:
            pickle.dump({"fn": fn, "args": args, "memory": memory, "parent": os.getpid(), "imports": tuple(imports)}, f,
                        protocol=pickle.HIGHEST_PROTOCOL)
        os.lseek(task_fd, 0, os.SEEK_SET)
        # copies above the targets, so that no dup2 below overwrites a source not yet copied
        high = [fcntl.fcntl(fd, fcntl.F_DUPFD_CLOEXEC, 10) for fd in (task_fd, log_fd, answer_fd, marker.fd)]
        fds += high
        actions = [(os.POSIX_SPAWN_DUP2, high[0], 0), (os.POSIX_SPAWN_DUP2, high[1], 1),
                   (os.POSIX_SPAWN_DUP2, high[1], 2), (os.POSIX_SPAWN_DUP2, high[2], _ANSWER_FD),
                   (os.POSIX_SPAWN_DUP2, high[3], _MARKER_FD)]
        boot = (f"import sys; sys.path[:] = {[p for p in sys.path if isinstance(p, str)]!r}; "
                "from carcosim.fmu.isolation import _spawned; _spawned()")
        return os.posix_spawn(sys.executable, [sys.executable, "-c", boot], os.environ, file_actions=actions,
                              setpgroup=0)
    finally:
        for fd in fds:
            os.close(fd)


class _Tail:
    """The last :data:`MAX_LOG_BYTES` of a stream, and how much came in all."""

    def __init__(self):
        self.data, self.total = bytearray(), 0

    def add(self, chunk: bytes) -> None:
        self.total += len(chunk)
        self.data += chunk
        if len(self.data) > 2 * MAX_LOG_BYTES:
            del self.data[:-MAX_LOG_BYTES]

    def lines(self) -> list:
        kept = bytes(self.data[-MAX_LOG_BYTES:])
        lines = kept.decode("utf-8", "replace").splitlines()
        if self.total > len(kept):
            lines = [f"[... {self.total - len(kept)} bytes of earlier output left out]"] + lines[1:]
        return lines


def _drain(fd: int, sink) -> bool:
    """Read what ``fd`` (non-blocking) holds into ``sink(chunk)``; whether it reached its end (EOF)."""
    while True:
        try:
            chunk = os.read(fd, 1 << 16)
        except BlockingIOError:
            return False
        if not chunk:
            return True
        sink(chunk)


def run_isolated(fn, *args, scratch, timeout: float = DEFAULT_TIMEOUT, memory_mib: int = DEFAULT_MEMORY,
                 imports: tuple = ()) -> Outcome:
    """Run ``fn(marker, *args)`` in a child process with a time and a memory limit.

    The child leads a process group of its own: when it has ended (or was killed), whatever it left in that group
    (a helper the FMU forked, a daemon it started with ``system("... &")``) is killed too. The answer and the
    output come through pipes: the parent waits for the child itself to end, not for the pipes to close (a helper
    that inherited them kept them open, and a finished FMU read as hung), and keeps the output's last
    :data:`MAX_LOG_BYTES` in memory (no file: 3 GB of output once filled the temporary folder).

    Parameters
    ----------
    fn : callable
        Called in the child as ``fn(marker, *args)``; it returns a JSON-able value. ``marker(text)`` says where it
        is (the FMI call about to be made). A module's function (it is pickled by name).
    *args
        Its arguments (pickled).
    scratch : path
        A private folder of the caller's: where the task and the marker live where the system has no memfd (as
        files without a name).
    timeout : float, optional
        Seconds the child may run; then it is killed and the outcome is ``hung``.
    memory_mib : int, optional
        MiB of address space the child may add to what it has when it starts (0: no limit); its soft and its hard
        limit, which it cannot raise again.
    imports : tuple of str, optional
        Modules the child imports before its memory limit is set, so that the limit is what ``fn`` itself adds
        (numpy's OpenBLAS reserves its buffers on import, and ends the process when it cannot).

    Returns
    -------
    Outcome
        How it ended.
    """
    marker = Marker(scratch)
    marker("starting")
    answer_read, answer_write = os.pipe()
    log_read, log_write = os.pipe()
    for fd in (answer_read, log_read):
        os.set_blocking(fd, False)
    memory = max(0, int(memory_mib)) << 20
    out = Outcome(memory_limit=memory)
    pid, group = 0, 0
    chunks: list = []
    size = [0]
    log = _Tail()
    start = time.monotonic()

    def keep_answer(chunk):
        size[0] += len(chunk)
        if size[0] <= MAX_RESULT_BYTES:
            chunks.append(chunk)

    try:
        with starting_children():  # the child starts with SIGINT and SIGTERM blocked until it set its own
            pid = group = _spawn(fn, args, marker, answer_write, log_write, memory, scratch, imports)
        os.close(answer_write)
        os.close(log_write)
        answer_write = log_write = -1
        deadline, wait_status, usage = start + timeout, None, None
        open_fds = [answer_read, log_read]
        while True:
            done, wait_status, usage = os.wait4(pid, os.WNOHANG)
            if done:  # ended: what it wrote is in the pipes, whoever else still holds them
                _drain(answer_read, keep_answer)
                _drain(log_read, log.add)
                break
            left = deadline - time.monotonic()
            if left <= 0:
                out.hung = True
                break
            ready, _, _ = select.select(open_fds, [], [], min(left, 0.02)) if open_fds else ([], [], [])
            if not open_fds:
                time.sleep(min(left, 0.02))
            for fd in ready:
                if _drain(fd, keep_answer if fd == answer_read else log.add):
                    open_fds.remove(fd)
            if size[0] > MAX_RESULT_BYTES:
                out.error = f"the child's answer exceeds {MAX_RESULT_BYTES} bytes"
                break
        if out.hung or out.error:
            os.kill(pid, signal.SIGKILL)
            _, wait_status, usage = os.wait4(pid, 0)
        pid = 0
        out.wall_time = time.monotonic() - start
        out.peak_rss = usage.ru_maxrss * 1024
        if os.WIFSIGNALED(wait_status) and not out.hung:
            out.signal = signal.Signals(os.WTERMSIG(wait_status)).name
        elif not out.hung and out.error is None:
            silent = {"error": f"ended without an answer (exit status {os.WEXITSTATUS(wait_status)})"}
            try:
                answer = json.loads(b"".join(chunks)) if chunks else silent
            except ValueError:
                answer = {"error": "its answer was not readable"}
            if not isinstance(answer, dict):
                answer = {"error": "its answer was not readable"}
            out.result, out.error = answer.get("result"), answer.get("error")
    finally:
        if pid > 0:  # interrupted while waiting: the child goes with us
            try:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass
        if group > 0:  # what the child left behind in its group (forked helpers, daemons) goes as well
            try:
                os.killpg(group, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        for fd in (answer_read, log_read, answer_write, log_write):
            if fd >= 0:
                os.close(fd)
        out.call = marker.read()
        out.signalled = marker.notes()
        if out.call.startswith(LOST):
            out.call = out.call[len(LOST):]
            out.lost_descriptor_in = out.call or "a call it did not announce"
        marker.close()
        out.log = log.lines()
    return out
