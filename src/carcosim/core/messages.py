"""carcosim's message catalogue: each refusal of an FMU's step or value, and each loss of control, declared once
with a code and a template.

The Python slaves format their messages from here (the core is bundled into the FMUs); the native FMUs from
``fmu_src/native/carcosim_messages.h``, generated from this module (:mod:`carcosim.fmu.cmessages`; a test says when
it is due). An FMU logs a catalogued message under the FMI log category :attr:`Message.category`
(``carcosim.CC301`` ...), which its model description declares (``LogCategories``), so that carcosim's master
classifies a refused step by its category and code, and reads the message's fields back with the template's own
parser (:meth:`Message.parse`), never with a regular expression of its own over English.

Every field of a template is text: numbers are given as Python's ``repr`` (the C side's ``cc_repr`` writes the same
digits), so one template serves both languages (``{name}`` is ``%s`` in C).

Standard library only.
"""

from __future__ import annotations

import re
import string

from .records import Record, record

__all__ = ["Message", "CATALOGUE", "STEP_REFUSED", "by_category", "INVALID_PARAMETER", "INPUT_NOT_FINITE",
           "STATE_NOT_FINITE", "LOSS_OF_CONTROL", "POSE_NOT_FINITE", "LAW_NOT_EVALUABLE", "OUTPUT_NOT_FINITE",
           "CATEGORY_PREFIX"]

CATEGORY_PREFIX = "carcosim."
STEP_REFUSED = "; step refused"  # the end of every refused step's message


@record(frozen=True, repr=False, eq=False)
class Message(Record):
    """One catalogued message: ``code`` (``CC`` and three digits: 1xx a refused value, 2xx a refused step of the
    plant, 3xx of the controller), ``name`` (its C identifier's stem), ``status`` ("error" or "discard", the FMI
    status it is logged with), ``template`` (``str.format`` fields, all text), ``description``."""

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
        """The message with its fields (each converted with ``str``).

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
        return self.template.format(**{k: str(v) for k, v in fields.items()})

    def c_format(self) -> str:
        """The template as a C printf format: each field ``%s``, each ``%`` doubled."""
        parts = []
        for text, field, _spec, _conv in string.Formatter().parse(self.template):
            parts.append(text.replace("%", "%%"))
            if field:
                parts.append("%s")
        return "".join(parts)

    def parse(self, message: str) -> dict | None:
        """The fields of ``message`` if it is this message (the text between the template's fixed parts, each field
        the shortest that lets the whole message match), else None.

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
        for text, field, _spec, _conv in string.Formatter().parse(self.template):
            pattern.append(re.escape(text))
            if field:
                names.append(field)
                pattern.append(f"(?P<{field}>.*?)")
        m = re.fullmatch("".join(pattern), message, flags=re.S)
        return {n: m.group(n) for n in names} if m else None


def _m(code, name, status, template, description) -> Message:
    return Message(code, name, status, template, description)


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

CATALOGUE = (INVALID_PARAMETER, INPUT_NOT_FINITE, STATE_NOT_FINITE, LOSS_OF_CONTROL, POSE_NOT_FINITE,
             LAW_NOT_EVALUABLE, OUTPUT_NOT_FINITE)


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
