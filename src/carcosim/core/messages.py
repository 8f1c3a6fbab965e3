"""carcosim's message catalogue: each refusal of an FMU's step or value, and each loss of control, declared once
with a code and a template.

The Python slaves format their messages from here (the core is bundled into the FMUs); the native FMUs from
``fmu_src/native/carcosim_messages.h``, generated from this module (:mod:`carcosim.fmu.cmessages`; a test says when
it is due). An FMU logs a catalogued message under the FMI log category :attr:`Message.category`
(``carcosim.CC301`` ...), which its model description declares (``LogCategories``), so that carcosim's master
classifies a refused step by its category and code, and reads the message's fields back with the template's own
parser (:meth:`Message.parse`), never with a regular expression of its own over English.

A field of a template is text (``{name}``, ``%s`` in C: a model's numbers are given as Python's ``repr``, which the
C side's ``cc_repr`` writes with the same digits), a double written with 17 significant digits (``{t:.17g}``,
``%.17g``) or a count (``{n:d}``, ``%llu`` of an unsigned long long), so one template serves both languages.

Codes: CC0xx the FMU contract's own refusals (its state machine and arguments, fmu_src/contract/cc_core.c, whose
messages begin with the FMI call), CC1xx a refused value or state of a model, CC2xx a refused step of the plant,
CC3xx of the controller (a model's message, which the FMU logs after the call's name, "fmi2SetReal: ...").

Standard library only.
"""

from __future__ import annotations

import re
import string

from .records import Record, record

__all__ = ["Message", "CATALOGUE", "STEP_REFUSED", "by_category", "INVALID_PARAMETER", "INVALID_STATE_VALUE",
           "NOT_ALLOWED", "AFTER_FATAL", "BAD_EXPERIMENT", "NULL_ARRAY", "UNKNOWN_REFERENCE", "WRONG_TYPE",
           "NOT_SETTABLE", "BAD_STEP_SIZE", "STEP_NOT_FROM_HERE", "PAST_STOP", "NOT_A_STATE", "NULL_STATE_POINTER",
           "WRONG_SIZE", "NOT_SERIALIZED", "NON_FINITE_TIME", "NOT_SUPPORTED", "WRONG_GUID", "INPUT_NOT_FINITE",
           "STATE_NOT_FINITE", "LOSS_OF_CONTROL", "POSE_NOT_FINITE", "LAW_NOT_EVALUABLE", "OUTPUT_NOT_FINITE",
           "CATEGORY_PREFIX"]

CATEGORY_PREFIX = "carcosim."
_C_CONVERSIONS = {"": "%s", ".17g": "%.17g", "d": "%llu"}  # a field's format in Python, and in C
_PATTERNS = {"": ".*?", ".17g": r"[-+]?(?:\d[\d.]*(?:e[-+]?\d+)?|inf|nan)", "d": r"\d+"}  # what each writes
STEP_REFUSED = "; step refused"  # the end of every refused step's message


@record(frozen=True, repr=False, eq=False)
class Message(Record):
    """One catalogued message: ``code`` (``CC`` and three digits: see the module), ``name`` (its C identifier's
    stem), ``status`` ("error" or "discard", the FMI status it is logged with), ``template`` (``str.format``
    fields: text, ``.17g`` or ``d``), ``description``."""

    code: str
    name: str
    status: str
    template: str
    description: str

    @property
    def category(self) -> str:
        """The FMI log category it is logged under, as the model description declares it."""
        return CATEGORY_PREFIX + self.code

    @property
    def fields(self) -> tuple:
        """The template's field names, in order."""
        return tuple(f for _text, f, _spec, _conv in string.Formatter().parse(self.template) if f)

    def text(self, **fields) -> str:
        """The message with its fields (a text field converted with ``str``, a typed one formatted as its spec says).

        Parameters
        ----------
        **fields
            One value per field of the template.

        Returns
        -------
        str
            The message.
        """
        if set(fields) != set(self.fields):
            raise KeyError(f"{self.code}: fields {sorted(fields)}, the template has {list(self.fields)}")
        specs = {f: spec for _t, f, spec, _c in string.Formatter().parse(self.template) if f}
        return self.template.format(**{k: v if specs[k] else str(v) for k, v in fields.items()})

    def c_format(self) -> str:
        """The template as a C printf format: a text field ``%s``, ``.17g`` ``%.17g``, ``d`` ``%llu``; each ``%``
        doubled."""
        parts = []
        for text, field, spec, _conv in string.Formatter().parse(self.template):
            parts.append(text.replace("%", "%%"))
            if field:
                if spec not in _C_CONVERSIONS:
                    raise ValueError(f"{self.code}: field {field} has the format {spec!r}, which C has not")
                parts.append(_C_CONVERSIONS[spec])
        return "".join(parts)

    def parse(self, message: str) -> dict | None:
        """The fields of ``message`` if it is this message (a number field what its format writes, a text field the
        shortest text that lets the whole message match), else None.

        Parameters
        ----------
        message : str
            A logged message.

        Returns
        -------
        dict or None
            ``{field: text}``.
        """
        pattern, names = [], []
        for text, field, spec, _conv in string.Formatter().parse(self.template):
            pattern.append(re.escape(text))
            if field:
                names.append(field)
                pattern.append(f"(?P<{field}>{_PATTERNS[spec or '']})")
        m = re.fullmatch("".join(pattern), message, flags=re.S)
        return {n: m.group(n) for n in names} if m else None


def _m(code, name, status, template, description) -> Message:
    return Message(code, name, status, template, description)


# the FMU contract's own refusals (cc_core.c): the call first; state and type names, the standard's name and its
# calls are the layer's words (its dialect), given as fields
NOT_ALLOWED = _m("CC001", "NOT_ALLOWED", "error", "{call}: not allowed in state '{state}' ({standard} allows it in: "
                 "{allowed})", "a call in a state where the standard forbids it")
AFTER_FATAL = _m("CC002", "AFTER_FATAL", "error", "{call}: not allowed after {fatal}; only {free} may be called",
                 "a call to an instance that returned a fatal status")
BAD_EXPERIMENT = _m("CC003", "BAD_EXPERIMENT", "error", "{call}: startTime = {start:.17g}, stopTime = {stop:.17g}: "
                    "the start must be finite and the stop (when defined) not before it",
                    "an experiment that starts at no finite time or stops before it starts")
NULL_ARRAY = _m("CC004", "NULL_ARRAY", "error", "{call}: {n:d} value references but a NULL array",
                "a get or set of values with no array")
UNKNOWN_REFERENCE = _m("CC005", "UNKNOWN_REFERENCE", "error", "{call}: no variable has the value reference {vr:d}",
                       "a value reference no variable has")
WRONG_TYPE = _m("CC006", "WRONG_TYPE", "error", "{call}: {name} (value reference {vr:d}) is a {type} variable, not "
                "{article} {wanted} one{note}", "a variable got or set by a call of another type")
NOT_SETTABLE = _m("CC007", "NOT_SETTABLE", "error", "{call}: {name} (value reference {vr:d}) is a {variability} "
                  "{causality}; it cannot be set in state '{state}' ({standard} sets inputs, and parameters before "
                  "initialization ends, tunable ones after)", "a variable set where the standard forbids it")
BAD_STEP_SIZE = _m("CC008", "BAD_STEP_SIZE", "error", "{call}: communicationStepSize = {h:.17g} at t = {t:.17g}; it "
                   "must be finite and > 0", "a step of no positive finite size")
STEP_NOT_FROM_HERE = _m("CC009", "STEP_NOT_FROM_HERE", "error", "{call}: currentCommunicationPoint = {t:.17g}, but "
                        "this FMU is at t = {time:.17g} (a step must start where the last one ended; restore an FMU "
                        "state to go back)", "a step that does not start at the instance's time")
PAST_STOP = _m("CC017", "PAST_STOP", "error", "{call}: a step to t = {t_end:.17g} goes past stopTime = {stop:.17g}, "
               "which the experiment declared (the FMU computes no further)",
               "a step beyond the stopTime the experiment declared (FMI 2.0 and 3.0: the FMU reports an error)")
NOT_A_STATE = _m("CC010", "NOT_A_STATE", "error", "{call}: not an FMU state of this instance (NULL, already freed, or "
                 "another instance's)", "an FMU state pointer this instance did not hand out, or freed")
NULL_STATE_POINTER = _m("CC011", "NULL_STATE_POINTER", "error", "{call}: FMUstate is NULL",
                        "no place to write an FMU state to")
WRONG_SIZE = _m("CC012", "WRONG_SIZE", "error", "{call}: size {size:d} is not the one {size_call} gave "
                "({expected:d})", "a serialization buffer of another size than announced")
NOT_SERIALIZED = _m("CC013", "NOT_SERIALIZED", "error", "{call}: not a serialized state of this FMU ({size:d} bytes)",
                    "bytes that are no serialized FMU state of this FMU")
NON_FINITE_TIME = _m("CC014", "NON_FINITE_TIME", "error", "{call}: the serialized state has a non-finite time",
                     "a serialized FMU state whose time is NaN or infinite")
NOT_SUPPORTED = _m("CC015", "NOT_SUPPORTED", "error", "{call}: not supported ({why})",
                   "a call of the standard this FMU does not offer (the model description says so)")
WRONG_GUID = _m("CC016", "WRONG_GUID", "error", "{call}: the GUID {token} is not this FMU's ({guid}): the model "
                "description and the binary belong to different FMUs", "instantiation with another FMU's GUID")

INVALID_PARAMETER = _m("CC101", "INVALID_PARAMETER", "error", "invalid parameter {name} = {value}: {reason}",
                       "a parameter value outside its domain, or a set of values that is not valid as a whole")
INPUT_NOT_FINITE = _m("CC201", "INPUT_NOT_FINITE", "discard",
                      "input {name} = {value} is not finite at t = {t}" + STEP_REFUSED,
                      "the plant refused a step: an input is NaN or infinite")
STATE_NOT_FINITE = _m("CC202", "STATE_NOT_FINITE", "discard",
                      "the state became non-finite over [{t}, {t_end}]" + STEP_REFUSED,
                      "the plant refused a step: its state would leave the finite numbers")
LOSS_OF_CONTROL = _m("CC301", "LOSS_OF_CONTROL", "discard", "loss of control at t = {t}: {reason}" + STEP_REFUSED,
                     "the controller refused a step: the closed loop left the domain where the law is defined "
                     "(the quantity, its value and the declared bound in the reason)")
POSE_NOT_FINITE = _m("CC302", "POSE_NOT_FINITE", "discard", "non-finite input {inputs} at t = {t}" + STEP_REFUSED,
                     "the controller refused a step: a measured pose is NaN or infinite")
LAW_NOT_EVALUABLE = _m("CC303", "LAW_NOT_EVALUABLE", "discard",
                       "the control law cannot be evaluated at t = {t}: {why}" + STEP_REFUSED,
                       "the controller refused a step: the law is singular or divides by zero there")
OUTPUT_NOT_FINITE = _m("CC304", "OUTPUT_NOT_FINITE", "discard",
                       "the control law gave a non-finite output at t = {t}" + STEP_REFUSED,
                       "the controller refused a step: the law's output left the finite numbers")

INVALID_STATE_VALUE = _m("CC102", "INVALID_STATE_VALUE", "error", "the state holds an invalid value of {name}",
                         "an FMU state (restored, or deserialized from outside) with a value outside its domain")

CATALOGUE = (NOT_ALLOWED, AFTER_FATAL, BAD_EXPERIMENT, NULL_ARRAY, UNKNOWN_REFERENCE, WRONG_TYPE, NOT_SETTABLE,
             BAD_STEP_SIZE, STEP_NOT_FROM_HERE, PAST_STOP, NOT_A_STATE, NULL_STATE_POINTER, WRONG_SIZE, NOT_SERIALIZED,
             NON_FINITE_TIME, NOT_SUPPORTED, WRONG_GUID, INVALID_PARAMETER, INVALID_STATE_VALUE, INPUT_NOT_FINITE,
             STATE_NOT_FINITE, LOSS_OF_CONTROL, POSE_NOT_FINITE, LAW_NOT_EVALUABLE, OUTPUT_NOT_FINITE)


def by_category(category: str | None) -> Message | None:
    """The catalogued message logged under ``category``, or None (another category, or none).

    Parameters
    ----------
    category : str or None
        An FMI log category.

    Returns
    -------
    Message or None
        Its entry.
    """
    return next((m for m in CATALOGUE if m.category == category), None)
