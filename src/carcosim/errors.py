"""The exceptions of carcosim. Each names its culprit; the CLI turns them into one line and a non-zero exit."""

from __future__ import annotations

from .core.errors import CarcosimError, InvalidParameter, SingularControl
from .core.messages import LOSS_OF_CONTROL

__all__ = [
    "CarcosimError",
    "InvalidParameter",
    "SingularControl",
    "ScenarioError",
    "SspError",
    "OverrideError",
    "SimulationError",
    "Diverged",
    "ResultError",
    "SweepError",
    "FolderBusy",
    "WorkerDied",
    "Interrupted",
    "Terminated",
]


# CarcosimError is defined in the pure core, so that InvalidParameter and SingularControl (raised there) belong to
# the same hierarchy: catching CarcosimError catches every error carcosim raises on purpose.


class ScenarioError(CarcosimError):
    """An unknown scenario name or a malformed scenario file."""


class SspError(CarcosimError):
    """A malformed SSP archive or system structure: names the file and the element."""


class OverrideError(CarcosimError):
    """A ``--set INSTANCE.PARAM=VALUE`` override naming an unknown instance or variable, or of the wrong type."""


class SimulationError(CarcosimError):
    """An FMU call failed during a co-simulation.

    Attributes: ``instance`` (the component), ``call`` (the FMI function), ``time`` (the communication point),
    ``log`` (the messages the FMU logged, oldest first), ``codes`` (those of them it logged under a category of
    carcosim's message catalogue, :mod:`carcosim.core.messages`: ``(category, message)`` pairs).
    """

    def __init__(self, instance: str, call: str, time: float, detail: str = "", log=(), codes=()):
        self.instance = instance
        self.call = call
        self.time = time
        self.log = list(log)
        self.codes = list(codes)
        msg = f"{instance}: {call} failed at t = {time!r} s"
        if detail:
            msg += f": {detail}"
        if self.log:
            msg += "\n  FMU log:\n" + "\n".join("    " + log_line(line) for line in self.log[-20:])
        super().__init__(msg)


MAX_LOG_LINE = 500  # characters of an FMU's log line quoted in a message (one of 1.7 MB was quoted whole)


def log_line(line: str) -> str:
    """An FMU's log line as a message quotes it: at most :data:`MAX_LOG_LINE` characters, saying how long it was."""
    return line if len(line) <= MAX_LOG_LINE else f"{line[:MAX_LOG_LINE]} [... {len(line)} characters in all]"


class Diverged(SimulationError):
    """The closed loop left the domain where the control law is defined (a loss of control, which the controller
    FMU reports by refusing its step): ``time`` is the sample, ``reason`` names the quantity, its value and the
    bound. Raised in place of the plain :class:`SimulationError` of that refused step."""

    def __init__(self, failed: SimulationError, time: float, reason: str):
        CarcosimError.__init__(self, f"the loop lost control at t = {time!r} s: {reason} (the {failed.instance} "
                                     "refused its step; the run stops before any value overflows)")
        self.instance, self.call, self.time, self.log = failed.instance, failed.call, time, failed.log
        self.codes = failed.codes
        self.reason = reason

    @classmethod
    def of(cls, e: SimulationError) -> "Diverged | None":
        """The loss of control behind ``e``: the FMU's last message logged under the catalogue's category of a loss
        of control (:data:`~carcosim.core.messages.LOSS_OF_CONTROL`), its reason read back by the catalogue's
        template; None when there is none. Its time is the master's: the communication point of the refused step
        (``t0 + n h``, as the rows and the reference count it), not the time the FMU wrote, which its own arithmetic
        (``t + h``, step after step) can put a bit off the clock."""
        for category, message in reversed(getattr(e, "codes", ())):
            if category == LOSS_OF_CONTROL.category:
                fields = LOSS_OF_CONTROL.parse(message)
                return cls(e, e.time, fields["reason"]) if fields is not None else None
        return None


class ResultError(CarcosimError):
    """A results folder or file that is missing or malformed."""


class SweepError(CarcosimError):
    """A malformed sweep specification, or an output folder that holds a different sweep."""


class FolderBusy(CarcosimError):
    """An output folder another carcosim process is writing into (exit status 2: choose another or wait)."""


class WorkerDied(SimulationError):
    """A sweep's worker process died (killed, out of memory): not bad input, so exit status 1."""

    def __init__(self, message: str):
        CarcosimError.__init__(self, message)
        self.instance, self.call, self.time, self.log = "sweep", "worker", float("nan"), []


class Interrupted(KeyboardInterrupt):
    """SIGINT (Ctrl-C), raised by carcosim's command line (carcosim.interrupts says why a subclass), with exit status
    130."""


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised by carcosim's command line where Python would die without cleaning up; handled like Ctrl-C
    (the rows so far kept as results.incomplete.csv), with exit status 143."""
