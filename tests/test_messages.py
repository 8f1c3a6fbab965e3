"""carcosim's message catalogue (core/messages.py): each refusal of a step or a value, and each loss of control,
declared once with a code and a template; the native FMUs' copy generated from it (carcosim_messages.h); every FMU
of both flavours and both FMI versions logs them under the catalogue's categories, which its model description
declares; and carcosim's master classifies a refused step by that category, not by the words of the message."""

import re
import zipfile

import pytest

import foreign_fmus
from carcosim.core.messages import CATALOGUE, LOSS_OF_CONTROL, STEP_REFUSED, by_category
from carcosim.cosim import Execution, RunSettings, run_scenario
from carcosim.errors import Diverged, SimulationError
from carcosim.scenarios import BUILTIN, apply_overrides
from carcosim.ssp import read_system

AWKWARD = ["0.87", "nan", "-1e+300", "a: b; c", "x = 1, y = inf", "[0.0, 1.0]", ""]


def test_the_catalogue_has_one_code_one_category_and_one_c_name_per_message():
    assert len({m.code for m in CATALOGUE}) == len({m.category for m in CATALOGUE}) == \
        len({m.name for m in CATALOGUE}) == len(CATALOGUE)
    for m in CATALOGUE:
        assert re.fullmatch(r"CC[0123]\d\d", m.code) and m.status in ("error", "discard"), m
        assert by_category(m.category) is m
        # a refused step says so, and only a refused step; the contract's own refusals begin with the call
        assert m.template.endswith(STEP_REFUSED) == (m.status == "discard") == (m.code[2] in "23"), m
        assert m.template.startswith("{call}: ") == (m.code[2] == "0"), m
    assert by_category("logStatusDiscard") is None and by_category(None) is None


@pytest.mark.parametrize("message", CATALOGUE, ids=lambda m: m.code)
def test_a_message_reads_back_its_fields_and_its_c_format_has_one_s_per_field(message):
    for k, value in enumerate(AWKWARD):
        # the other fields plain numbers, the last text field the awkward text: read back exactly (as text)
        typed = {f: spec for _t, f, spec, _c in __import__("string").Formatter().parse(message.template) if f}
        fields = {f: (k + i if typed[f] == "d" else 1.5 * i - k) if typed[f] else repr(1.5 * i - k)
                  for i, f in enumerate(message.fields)}
        texts = [f for f in message.fields if not typed[f]]
        if texts:
            fields[texts[-1]] = value
        text = message.text(**fields)
        expected = {f: format(v, typed[f]) if typed[f] else v for f, v in fields.items()}
        assert message.parse(text) == expected, (text, message.parse(text))
        # any text fields at all: what is read back writes the same text
        every = {f: fields[f] if typed[f] else AWKWARD[(k + i) % len(AWKWARD)] for i, f in enumerate(message.fields)}
        text = message.text(**every)
        back = {f: (int(v) if typed[f] == "d" else float(v)) if typed[f] else v
                for f, v in message.parse(text).items()}
        assert message.text(**back) == text
    c = message.c_format()
    conversions = re.findall(r"%(?:s|\.17g|llu)", c)
    assert len(conversions) == len(message.fields) and "%" not in re.sub(r"%(?:s|\.17g|llu)|%%", "", c)
    assert message.parse("something else entirely") is None
    with pytest.raises(KeyError):
        message.text()


def _categories(fmu) -> set:
    with zipfile.ZipFile(fmu) as z:
        md = z.read("modelDescription.xml").decode()
    return set(re.findall(r'<Category name="([^"]+)"', md))


def test_every_fmu_declares_the_catalogues_categories(built):
    kinds = {"pythonfmu FMI 2.0": built, "pythonfmu FMI 3.0": built["fmi3"], "native FMI 2.0": built["native"],
             "native FMI 3.0": built["native"]["fmi3"]}
    for kind, fmus in kinds.items():
        for model in ("CarPlant", "IsmcController"):
            assert {m.category for m in CATALOGUE} <= _categories(fmus[model]), (kind, model)


@pytest.mark.parametrize("kind", ["pythonfmu FMI 2.0", "pythonfmu FMI 3.0", "native FMI 2.0", "native FMI 3.0"])
def test_a_loss_of_control_is_logged_under_its_category_by_every_kind_of_fmu(built, kind):
    ssp = {"pythonfmu FMI 2.0": built, "pythonfmu FMI 3.0": built["fmi3"], "native FMI 2.0": built["native"],
           "native FMI 3.0": built["native"]["fmi3"]}[kind]["ssp"]
    sc = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a_u2", 30.0)]).with_settings(stop=1.0)
    with pytest.raises(Diverged) as e:
        run_scenario(sc, ssp, None, RunSettings())
    categories = [c for c, _m in e.value.codes]
    assert categories[-1] == LOSS_OF_CONTROL.category, e.value.codes
    assert LOSS_OF_CONTROL.parse(e.value.codes[-1][1])["reason"] == e.value.reason
    assert e.value.instance == "controller"


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("engine", ["c", "python"])
def test_the_master_classifies_a_refused_step_by_its_category_not_by_its_words(tmp_path, fmi, engine):
    """An FMU carcosim did not write that refuses its 3rd step with carcosim's very words of a loss of control,
    under the status's category: a failed step, not a loss of control. The same FMU logging them under the
    catalogue's category: a loss of control, its reason read back by the catalogue's template."""
    outcomes = {}
    for category in ("logStatusDiscard", LOSS_OF_CONTROL.category):
        name = f"Refuses{fmi}{'Coded' if category.startswith('carcosim') else 'Plain'}"
        fmu = foreign_fmus.build(tmp_path, name, fmi=fmi,
                                 defines=("REFUSE_AT=3", f'REFUSE_CATEGORY="{category}"'),
                                 edit=foreign_fmus.outputs_on_states_only)
        system = read_system(foreign_fmus.ssp(tmp_path, name.lower(), fmu))
        try:
            with pytest.raises(SimulationError) as err:
                Execution(system, engine=engine).run({}, 0.0, 1e-3, 10)
        finally:
            system.close()
        outcomes[category] = Diverged.of(err.value)
        assert "loss of control at t = 0.004" in "\n".join(err.value.log)  # the same words either way
    assert outcomes["logStatusDiscard"] is None
    coded = outcomes[LOSS_OF_CONTROL.category]
    assert coded is not None and coded.reason == "|phi| = 2.0 rad reached max_steering = 1.57 rad", coded


@pytest.mark.parametrize("kind", ["pythonfmu FMI 2.0", "pythonfmu FMI 3.0", "native FMI 2.0", "native FMI 3.0"])
def test_the_contracts_refusals_come_under_their_categories_in_each_standards_words(built, kind):
    """A step before initialization is the contract's CC001 in every kind of FMU: the same category, the template's
    fields read back, and the standard's own names of the call and of the states."""
    from carcosim.core.messages import NOT_ALLOWED
    from carcosim.cosim.slave import open_slave

    fmus = {"pythonfmu FMI 2.0": built, "pythonfmu FMI 3.0": built["fmi3"], "native FMI 2.0": built["native"],
            "native FMI 3.0": built["native"]["fmi3"]}[kind]
    s = open_slave("early", fmus["CarPlant"])
    try:
        from fmpy.fmi1 import FMICallException

        s.instantiate()
        with pytest.raises(FMICallException):
            s.fmu.doStep(0.0, 1e-3)
        (category, message), = s.codes
    finally:
        s.close()
    fields = NOT_ALLOWED.parse(message)
    assert category == NOT_ALLOWED.category and fields is not None, (category, message)
    version = "3" if "3.0" in kind else "2"
    assert fields["call"] == f"fmi{version}DoStep" and fields["state"] == "instantiated"
    assert fields["standard"] == f"FMI {version}.0"
    assert fields["allowed"] == ("step mode" if version == "3" else "step complete")


@pytest.mark.parametrize("kind", ["pythonfmu FMI 2.0", "pythonfmu FMI 3.0", "native FMI 2.0", "native FMI 3.0"])
def test_no_step_goes_past_the_stop_time_the_experiment_declared(built, kind):
    """FMI says an FMU computes no further than a declared stopTime: ten steps of 1 ms reach a stopTime of 10 ms
    (the last one by the sum of the steps, a hair off 0.01), the eleventh is refused as the catalogue's CC017, and
    an experiment without a stopTime steps on."""
    from fmpy.fmi1 import FMICallException

    from carcosim.core.messages import PAST_STOP
    from carcosim.cosim.slave import open_slave

    fmus = {"pythonfmu FMI 2.0": built, "pythonfmu FMI 3.0": built["fmi3"], "native FMI 2.0": built["native"],
            "native FMI 3.0": built["native"]["fmi3"]}[kind]
    for stop in (0.01, None):
        s = open_slave("stops", fmus["CarPlant"])
        try:
            s.instantiate()
            if "3.0" in kind:
                s.fmu.enterInitializationMode(startTime=0.0, stopTime=stop)
            else:
                s.fmu.setupExperiment(startTime=0.0, stopTime=stop)
                s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
            t = 0.0
            for _ in range(10):
                s.fmu.doStep(t, 1e-3)
                t += 1e-3
            assert t != 0.01  # the sum of the steps is not the stop's double: the tolerance matters
            if stop is None:
                s.fmu.doStep(t, 1e-3)
                assert not s.codes
                continue
            with pytest.raises(FMICallException):
                s.fmu.doStep(t, 1e-3)
            (category, message), = s.codes
        finally:
            s.close()
        fields = PAST_STOP.parse(message)
        assert category == PAST_STOP.category and fields is not None, message
        assert float(fields["stop"]) == 0.01 and float(fields["t_end"]) == t + 1e-3
