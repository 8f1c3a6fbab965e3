"""carcosim's master on SSP systems that are not CarIsmc: FMUs of C written here against fmpy's FMI headers
(tests/data/foreign/foreign.c: an integrator x' = k u, and with -DGAIN a gain x = k u with direct feed-through), in
FMI 2.0 and 3.0, in systems written by hand (tests/systems.py). Compared with libcosim where it has the feature, with
loops written here otherwise; the refusals named, exit 2."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import foreign_fmus
from systems import binding, connector, libcosim_values, write_ssp

from carcosim.cosim import RunSettings, run_scenario
from carcosim.analysis.anysystem import system_scenario
from carcosim.io.results import read_results
from carcosim.ssp import read_system

XU = [connector("x", "output"), connector("u", "input")]


@pytest.fixture(scope="module")
def blocks(tmp_path_factory):
    """``{(kind, fmi): fmu}``: the integrator and the gain, FMI 2.0 and 3.0."""
    folder = tmp_path_factory.mktemp("blocks")
    out = {}
    for fmi in (2, 3):
        out["integrator", fmi] = foreign_fmus.build(folder, f"Integrator{fmi}", fmi=fmi,
                                                    edit=foreign_fmus.outputs_on_states_only)
        out["gain", fmi] = foreign_fmus.build(folder, f"Gain{fmi}", fmi=fmi, defines=["GAIN"],
                                              edit=foreign_fmus.gain)
    return out


def _run(ssp, out=None, coupling="jacobi", engine="auto", overrides=()):
    system = read_system(ssp)
    try:
        sc = system_scenario(system, ssp, overrides)
        res = run_scenario(sc, system, out, RunSettings(coupling=coupling, engine=engine))
    finally:
        system.close()
    return res.columns


def _loop_system(tmp_path, blocks, fmi_integrator=2, fmi_gain=2, transform="", units=None, xu_units=(None, None),
                 stop=1.0, attributes=""):
    """dq (integrator, k = 2) and ft (gain, k = -0.5) in a loop: dq.x -> ft.u (with ``transform``), ft.x -> dq.u."""
    dq_units, ft_units = xu_units
    components = {
        "dq": (blocks["integrator", fmi_integrator], [connector("x", "output", dq_units), connector("u", "input")],
               {"k": 2.0}),
        "ft": (blocks["gain", fmi_gain], [connector("x", "output"), connector("u", "input", ft_units)], {"k": -0.5}),
    }
    connections = [("dq", "x", "ft", "u", transform, attributes), ("ft", "x", "dq", "u")]
    return write_ssp(tmp_path / "loop.ssp", components, connections, units=units, stop=stop)


_libcosim = libcosim_values  # (tests/systems.py)


@pytest.mark.parametrize("engine", ["c", "python"])
def test_a_loop_with_a_linear_transformation_gives_libcosims_values(tmp_path, blocks, engine):
    pytest.importorskip("libcosimpy")
    ssp = _loop_system(tmp_path, blocks, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    cols = _run(ssp, engine=engine)
    assert len(cols["time"]) == 101 and list(cols) == ["time", "dq.x", "dq.u", "ft.x", "ft.u"]
    theirs = _libcosim(ssp, 100, [("dq", "x"), ("ft", "x")])
    assert np.max(np.abs(theirs[:, 0] - cols["dq.x"][1:])) <= 1e-12
    assert np.max(np.abs(theirs[:, 1] - cols["ft.x"][1:])) <= 1e-12
    assert np.max(np.abs(cols["dq.x"])) > 0.05  # the loop moved (the offset drives it from rest to -1/12)


def _gs_loop(steps=101, h=0.01, k_dq=2.0, k_ft=-0.5):
    """The loop system's Gauss-Seidel run, written here: ``(t, dq.x, ft.x)``."""
    x, xs, ys = 0.0, [], []
    for _n in range(steps):  # at t_n: dq's x is known (no feed-through); ft reads it through the transformation
        y = k_ft * (x * 3.0 + 0.25)
        xs.append(x)
        ys.append(y)
        x = x + h * k_dq * y  # dq steps with u = ft's y of t_n (foreign.c: x += h * k * u)
    return np.arange(steps) * h, np.array(xs), np.array(ys)


def test_gauss_seidel_gives_the_bits_of_a_loop_written_here(tmp_path, blocks):
    ssp = _loop_system(tmp_path, blocks, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    _t, xs, ys = _gs_loop()
    for engine in ("c", "python"):
        cols = _run(ssp, coupling="gauss-seidel", engine=engine)
        assert np.array_equal(cols["dq.x"], xs) and np.array_equal(cols["ft.x"], ys), engine


@pytest.mark.parametrize("fmi", [(3, 2), (2, 3), (3, 3)], ids=["fmi3-into-fmi2", "fmi2-into-fmi3", "fmi3"])
def test_units_convert_across_a_connection_with_an_offset_in_any_fmi_mix(tmp_path, blocks, fmi):
    units = {"degC": {"K": 1, "factor": 1, "offset": 273.15}, "K": {"K": 1}}
    ssp = _loop_system(tmp_path, blocks, *fmi, units=units, xu_units=("degC", "K"))
    cols = _run(ssp, coupling="gauss-seidel")
    # the value ft reads is dq's x converted from degC to K (derived by hand: x + 273.15), every row
    assert np.array_equal(cols["ft.u"], cols["dq.x"] * 1.0 + 273.15)
    assert np.array_equal(cols["ft.x"], -0.5 * cols["ft.u"])


def test_a_linear_transformation_follows_the_unit_conversion(tmp_path, blocks):
    units = {"km": {"m": 1, "factor": 1000}, "m": {"m": 1}}
    ssp = _loop_system(tmp_path, blocks, units=units, xu_units=("km", "m"),
                       transform='<ssc:LinearTransformation factor="2" offset="1"/>')
    cols = _run(ssp, coupling="gauss-seidel")
    # SSP 1.0: target = factor * (source converted to the target's unit) + offset = 2 * (1000 x) + 1
    assert np.allclose(cols["ft.u"], 2.0 * (1000.0 * cols["dq.x"]) + 1.0, rtol=1e-15, atol=0)
    suppressed = _loop_system(tmp_path, blocks, units=units, xu_units=("km", "m"), attributes=
                              ' suppressUnitConversion="true"',
                              transform='<ssc:LinearTransformation factor="2" offset="1"/>')
    cols = _run(suppressed, coupling="gauss-seidel")  # the transformation instead of the conversion
    assert np.array_equal(cols["ft.u"], cols["dq.x"] * 2.0 + 1.0)


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "carcosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_carcosim_run_runs_any_system_and_check_checks_it_again(tmp_path, blocks):
    ssp = _loop_system(tmp_path, blocks, 3, 2, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    out = tmp_path / "out"
    proc = _cli("run", "--ssp", str(ssp), "--out", str(out), "--quiet", "--set", "ft.k=-1", "--stop", "0.5")
    assert proc.returncode == 0, proc.stderr
    assert "carcosim: checks: all 3 passed" in proc.stdout and "Traceback" not in proc.stderr
    cols = read_results(out)
    assert cols["time"][-1] == 0.5 and np.array_equal(cols["ft.x"], -1.0 * cols["ft.u"])  # --set reached ft.k
    record = json.loads((out / "run.json").read_text())
    assert record["kind"] == "system" and record["parameters"] == {"ft": {"k": -1.0}}
    checks = json.loads((out / "checks.json").read_text())
    assert [c["name"] for c in checks] == ["fmi_calls_ok", "all_values_finite", "reached_stop_time"]
    again = _cli("check", str(out))
    assert again.returncode == 0 and again.stdout.count("PASS") == 3, again.stdout + again.stderr
    assert record["units"] == {"time": "s", "dq.x": None, "dq.u": None, "ft.x": None, "ft.u": None}
    plotted = _cli("plot", str(out))
    assert plotted.returncode == 0, plotted.stderr
    assert sorted(p.name for p in out.glob("*.png")) == ["dq.png", "ft.png"]
    cut = tmp_path / "cut"  # a results.csv that stops short of the stop time fails the check again
    cut.mkdir()
    (cut / "run.json").write_bytes((out / "run.json").read_bytes())
    (cut / "results.csv").write_text("".join((out / "results.csv").read_text().splitlines(True)[:20]))
    short = _cli("check", str(cut))
    assert short.returncode == 1 and "FAIL reached_stop_time" in short.stdout, short.stdout + short.stderr


@pytest.mark.parametrize("case", ["scenario", "instance", "variable", "output", "type"])
def test_wrong_settings_on_any_system_are_named_before_the_folder(tmp_path, blocks, case):
    ssp = _loop_system(tmp_path, blocks)
    args = {"scenario": ["paper-ismc"], "instance": ["--set", "plant.L=1"], "variable": ["--set", "ft.gain=1"],
            "output": ["--set", "ft.x=1"], "type": ["--set", "ft.k=fast"]}[case]
    out = tmp_path / "out"
    proc = _cli("run", *args[:1] if case == "scenario" else (), "--ssp", str(ssp), "--out", str(out),
                *(args if case != "scenario" else ()))
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    expect = {"scenario": "a scenario ('paper-ismc')", "instance": "unknown instance 'plant'",
              "variable": "unknown variable ft.gain", "output": "ft.x is a", "type": "ft.k is a"}[case]
    assert expect in proc.stderr, proc.stderr
    assert not out.exists()


def _refusal(tmp_path, components, connections, units=None, extra=""):
    ssp = write_ssp(tmp_path / "bad.ssp", components, connections, units=units, extra_elements=extra)
    out = tmp_path / "out"
    proc = _cli("run", "--ssp", str(ssp), "--out", str(out), "--quiet")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    assert not (out / "results.csv").exists()
    return proc.stderr


def test_an_algebraic_loop_is_refused_naming_its_components_and_variables(tmp_path, blocks):
    comps = {"g1": (blocks["gain", 2], XU, {"k": 0.5}), "g2": (blocks["gain", 3], XU, {"k": -0.8})}
    err = _refusal(tmp_path, comps, [("g1", "x", "g2", "u"), ("g2", "x", "g1", "u")])
    assert "algebraic loop" in err and "g1.x -> g2.u" in err and "g2.x -> g1.u" in err, err
    # under Jacobi every input is the previous step's output: no loop to solve; each gain's output after a step is
    # its gain times the other's output one row before (derived by hand)
    cols = _run(tmp_path / "bad.ssp", coupling="jacobi")
    assert np.array_equal(cols["g1.x"][2:], 0.5 * cols["g2.x"][1:-1])
    assert np.array_equal(cols["g2.x"][2:], -0.8 * cols["g1.x"][1:-1])


def test_a_gain_between_two_integrators_in_a_loop_is_no_algebraic_loop(tmp_path, blocks):
    comps = {"i1": (blocks["integrator", 2], XU, {}), "g": (blocks["gain", 2], XU, {"k": -1.0})}
    ssp = write_ssp(tmp_path / "ok.ssp", comps, [("i1", "x", "g", "u"), ("g", "x", "i1", "u")])
    cols = _run(ssp, coupling="gauss-seidel")
    assert np.array_equal(cols["g.x"], -cols["i1.x"])  # the gain read after its input of the same t_n


def test_a_system_without_a_stop_time_asks_for_one(tmp_path, blocks):
    ssp = _loop_system(tmp_path, blocks)
    with zipfile.ZipFile(ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode().replace(' stopTime="1.0"', "")
    bare = tmp_path / "bare.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(bare, "w") as w:
        for item in z.infolist():
            w.writestr(item, ssd if item.filename == "SystemStructure.ssd" else z.read(item))
    proc = _cli("run", "--ssp", str(bare), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and "no stop time" in proc.stderr and "pass --stop" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()
    proc = _cli("run", "--ssp", str(bare), "--out", str(tmp_path / "o"), "--quiet", "--stop", "0.5")
    assert proc.returncode == 0, proc.stderr


def test_an_unknown_unit_and_units_of_two_dimensions_are_refused_by_name(tmp_path, blocks):
    ssp = _loop_system(tmp_path, blocks, units={"m": {"m": 1}}, xu_units=("km", "m"))
    out = tmp_path / "o1"
    proc = _cli("run", "--ssp", str(ssp), "--out", str(out), "--quiet")
    assert proc.returncode == 2 and "unknown unit 'km'" in proc.stderr and "dq.x -> ft.u" in proc.stderr, proc.stderr
    ssp = _loop_system(tmp_path, blocks, units={"m": {"m": 1}, "s": {"s": 1}}, xu_units=("m", "s"))
    proc = _cli("run", "--ssp", str(ssp), "--out", str(tmp_path / "o2"), "--quiet")
    assert proc.returncode == 2 and "not of one dimension" in proc.stderr, proc.stderr


def test_a_nested_system_and_a_string_connector_are_refused_by_name(tmp_path, blocks):
    comps = {"i1": (blocks["integrator", 2], XU, {}), "g": (blocks["gain", 2], XU, {})}
    err = _refusal(tmp_path, comps, [("i1", "x", "g", "u")], extra='<ssd:System name="inner"/>')
    assert "'inner'" in err and "nested system" in err, err
    comps = {"i1": (blocks["integrator", 2], [*XU, connector("label", "output", type_="String")], {}),
             "g": (blocks["gain", 2], XU, {})}
    err = _refusal(tmp_path, comps, [("i1", "x", "g", "u")])
    assert "i1.label is an FMI String" in err, err


TYPED = [connector("ticks", "output", type_="Integer"), connector("tock", "output", type_="Boolean"),
         connector("total", "output", type_="Integer"), connector("odd", "output", type_="Boolean"),
         connector("n", "input", type_="Integer"), connector("enable", "input", type_="Boolean")]


@pytest.mark.parametrize("fmi", [(2, 2), (3, 3), (2, 3), (3, 2)], ids=["fmi2", "fmi3", "fmi2-into-fmi3",
                                                                       "fmi3-into-fmi2"])
def test_integer_and_boolean_connections_in_both_engines_and_fmi_versions(tmp_path, fmi):
    """tests/data/typed/typed.c: a counts its steps (ticks, an Integer) and says whether the count is odd (tock, a
    Boolean); b adds its Integer input n to its total at each step while its Boolean input enable holds. a.ticks
    drives b.n, a.tock drives b.enable: b's total after step n is the sum of the odd counts up to n (derived by
    hand), and every value reaches the row as the double of an Integer, or 0 and 1."""
    comps = {"a": (foreign_fmus.typed(tmp_path, f"TypedA{fmi[0]}", fmi[0]), TYPED, {}),
             "b": (foreign_fmus.typed(tmp_path, f"TypedB{fmi[1]}", fmi[1]), TYPED, {})}
    ssp = write_ssp(tmp_path / "typed.ssp", comps, [("a", "ticks", "b", "n"), ("a", "tock", "b", "enable")],
                    stop=0.2)
    ticks = np.arange(21.0)
    total = np.concatenate([[0.0], np.cumsum(np.where(ticks % 2 == 1, ticks, 0))[:-1]])
    for engine in ("c", "python"):
        for coupling in ("gauss-seidel", "jacobi"):
            cols = _run(ssp, coupling=coupling, engine=engine)
            assert list(cols) == ["time", "a.ticks", "a.total", "a.tock", "a.odd", "a.n", "a.enable", "b.ticks",
                                  "b.total", "b.tock", "b.odd", "b.n", "b.enable"]
            assert np.array_equal(cols["a.ticks"], ticks) and np.array_equal(cols["a.tock"], ticks % 2)
            assert np.array_equal(cols["b.n"], ticks) and np.array_equal(cols["b.enable"], ticks % 2)
            assert np.array_equal(cols["b.total"], total), (engine, coupling, cols["b.total"])
            assert np.array_equal(cols["b.odd"], total % 2)
            assert np.array_equal(cols["a.n"], np.ones(21)) and np.array_equal(cols["a.enable"], np.ones(21))


def test_integer_and_boolean_connections_give_libcosims_values(tmp_path):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    fmu = foreign_fmus.typed(tmp_path, "Typed", 2)
    ssp = write_ssp(tmp_path / "typed.ssp", {"a": (fmu, TYPED, {}), "b": (fmu, TYPED, {})},
                    [("a", "ticks", "b", "n"), ("a", "tock", "b", "enable")], stop=0.2)
    cols = _run(ssp, coupling="jacobi")
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_ssp_file(str(ssp))
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    b = ex.slave_index_from_instance_name("b")
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(b)}
    theirs = []
    for _ in range(20):
        assert ex.step(1)
        theirs.append(obs.last_integer_values(b, [refs["total"]])[0])
    assert np.array_equal(np.array(theirs, dtype=float), cols["b.total"][1:])


def test_a_connection_between_mismatched_types_is_refused(tmp_path, blocks):
    comps = {"i1": (blocks["integrator", 2], [*XU, connector("count", "output", type_="Integer")], {}),
             "g": (blocks["gain", 2], XU, {})}
    err = _refusal(tmp_path, comps, [("i1", "count", "g", "u")])
    assert "type mismatch (Integer -> Real)" in err and "i1.count -> g.u" in err, err


# --- our FMUs with FMUs of others --------------------------------------------------------------------------------

def _controllers(built):
    return {"pythonfmu": (built["IsmcController"], 2), "native": (built["native"]["IsmcController"], 2),
            "native-fmi3": (built["native"]["fmi3"]["IsmcController"], 3)}


def _drive(tmp_path, controller, car):
    """IsmcController.fmu (instance ``ismc``) driving the car of tests/data/car/car.c (instance ``car``: its own
    names, headings in degrees, Heun's method), started where CarPlant starts (2 m, 2 m, 10 degrees)."""
    car_connectors = [connector(n, "output") for n in ("px", "py", "heading", "steer")] + [
        connector("speed", "input"), connector("steer_rate", "input")]
    ismc_connectors = [connector(n, "input") for n in ("x", "y", "theta", "phi")] + [
        connector(n, "output") for n in ("u1", "u2", "x_r", "y_r", "e_x", "e_y", "s1", "s2")]
    comps = {"car": (car, car_connectors, {"px0": 2.0, "py0": 2.0, "heading0": 10.0}),
             "ismc": (controller, ismc_connectors, {})}
    connections = [("car", "px", "ismc", "x"), ("car", "py", "ismc", "y"), ("car", "heading", "ismc", "theta"),
                   ("car", "steer", "ismc", "phi"), ("ismc", "u1", "car", "speed"), ("ismc", "u2", "car", "steer_rate")]
    return write_ssp(tmp_path / "drive.ssp", comps, connections, step=0.001, stop=20.0)


@pytest.mark.slow
def test_our_controller_drives_a_car_written_in_c_with_its_own_units_and_integrator(built, tmp_path):
    """The use the any-system master is for: IsmcController.fmu, in each flavour and FMI version, driving someone
    else's vehicle model. The car's degrees are converted to the controller's radians (and its rad/s back to deg/s)
    by the units both FMUs declare; the car reaches the path's end (the controller's x_r, y_r at tf) within a
    millimetre (it is the nominal car: no perturbation), and every flavour gives the same bits."""
    runs = {}
    for name, (controller, fmi) in _controllers(built).items():
        car = foreign_fmus.car(tmp_path, f"Car{fmi}", fmi)
        folder = tmp_path / name
        folder.mkdir()
        runs[name] = _run(_drive(folder, controller, car), coupling="gauss-seidel")
    cols = runs["pythonfmu"]
    assert cols["time"][-1] == 20.0
    end = np.hypot(cols["car.px"][-1] - cols["ismc.x_r"][-1], cols["car.py"][-1] - cols["ismc.y_r"][-1])
    assert end < 1e-3, end
    assert np.max(np.abs(cols["car.heading"] * (np.pi / 180) - cols["ismc.theta"])) < 1e-12  # converted, per row
    assert np.abs(cols["car.heading"][0] - 10.0) < 1e-12 and abs(cols["ismc.theta"][0] - np.radians(10.0)) < 1e-15
    for name, other in runs.items():
        assert all(np.array_equal(other[k], cols[k]) for k in cols), name


def test_carcosim_plant_driven_by_a_controller_of_others_runs(built, tmp_path):
    """CarPlant.fmu driven by two gain FMUs of foreign.c (a constant speed of 1.5 m/s, no steering): with the
    perturbation off, the car drives the straight line x = 2 + 1.5 t cos(10 deg), y = 2 + 1.5 t sin(10 deg)."""
    plant_connectors = [connector(n, "output") for n in ("x", "y", "theta", "phi")] + [
        connector("u1", "input"), connector("u2", "input")]
    gain = foreign_fmus.build(tmp_path, "Gain", defines=["GAIN"], edit=foreign_fmus.gain)
    comps = {"plant": (built["CarPlant"], plant_connectors, {"perturbation": False}),
             "speed": (gain, XU, {"k": 1.5}), "steering": (gain, XU, {"k": 0.0})}
    ssp = write_ssp(tmp_path / "driven.ssp", comps, [("speed", "x", "plant", "u1"), ("steering", "x", "plant", "u2")],
                    step=0.01, stop=2.0)
    cols = _run(ssp, coupling="gauss-seidel")
    theta0 = 0.17453292519943295
    assert np.max(np.abs(cols["plant.x"] - (2 + 1.5 * cols["time"] * np.cos(theta0)))) < 1e-12
    assert np.max(np.abs(cols["plant.y"] - (2 + 1.5 * cols["time"] * np.sin(theta0)))) < 1e-12


def test_the_systems_own_bindings_reach_its_components_over_their_own(tmp_path, blocks):
    """SSP 1.0: a binding of the system parametrizes its connectors (a system parameter connected to a component's
    parameter) and, by hierarchical names, its components' variables; a binding's prefix is prepended to the names
    of its parameter set ("dq." targets dq with bare names). They hold over the component's own binding."""
    comps = {"dq": (blocks["integrator", 2], XU, {"k": 1.0}),
             "ft": (blocks["gain", 2], [*XU, connector("k", "parameter")], {"k": 5.0})}
    ssp = write_ssp(tmp_path / "bound.ssp", comps, [("dq", "x", "ft", "u"), (None, "gain", "ft", "k")],
                    system_connectors=[connector("gain", "parameter")],
                    system_bindings=[binding({"gain": -2.0}, wrapped=False),
                                     binding({"k": 3.0}, prefix="dq.", wrapped=False)])
    system = read_system(ssp)
    try:
        assert system.component("ft").parameters == {"k": -2.0} and system.unapplied == []
        assert system.component("dq").parameters == {"k": 3.0}
    finally:
        system.close()
    cols = _run(ssp, coupling="gauss-seidel")
    assert np.array_equal(cols["ft.x"], -2.0 * cols["ft.u"])
    assert np.array_equal(cols["dq.x"][1:3], [0.01 * 3.0 * 1.0, 0.01 * 3.0 + 0.01 * 3.0 * 1.0])  # x' = 3 u, u = 1
    bad = write_ssp(tmp_path / "unknown.ssp", comps, [("dq", "x", "ft", "u")],
                    system_bindings=[binding({"nothing.k": 1.0}, wrapped=False)])
    proc = _cli("run", "--ssp", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and "the system binds 'nothing.k'" in proc.stderr, proc.stderr


def test_integer_and_boolean_mapping_transformations_map_what_they_list(tmp_path):
    """An IntegerMappingTransformation on a.ticks -> b.n maps 1 to 10 and 3 to 30 (values it does not list pass
    unchanged), a BooleanMappingTransformation on a.tock -> b.enable inverts it: b adds the even counts, the odd
    ones 1 and 3 mapped, in both engines and couplings (derived by hand)."""
    fmu = foreign_fmus.typed(tmp_path, "Typed", 2)
    fmu3 = foreign_fmus.typed(tmp_path, "Typed3", 3)
    integer = ('<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="10"/>'
               '<ssc:MapEntry source="3" target="30"/></ssc:IntegerMappingTransformation>')
    boolean = ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
               '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>')
    ssp = write_ssp(tmp_path / "mapped.ssp", {"a": (fmu, TYPED, {}), "b": (fmu3, TYPED, {})},
                    [("a", "ticks", "b", "n", integer), ("a", "tock", "b", "enable", boolean)], stop=0.2)
    ticks = np.arange(21.0)
    n = np.where(ticks == 1, 10.0, np.where(ticks == 3, 30.0, ticks))
    enable = 1.0 - ticks % 2
    total = np.concatenate([[0.0], np.cumsum(n * enable)[:-1]])
    for engine in ("c", "python"):
        for coupling in ("gauss-seidel", "jacobi"):
            cols = _run(ssp, coupling=coupling, engine=engine)
            assert np.array_equal(cols["b.n"], n) and np.array_equal(cols["b.enable"], enable)
            assert np.array_equal(cols["b.total"], total), (engine, coupling)
    huge = ("<ssc:IntegerMappingTransformation>" + "".join(f'<ssc:MapEntry source="{k}" target="0"/>'
                                                            for k in range(10_001))
            + "</ssc:IntegerMappingTransformation>")
    endless = write_ssp(tmp_path / "endless.ssp", {"a": (fmu, TYPED, {}), "b": (fmu, TYPED, {})},
                        [("a", "ticks", "b", "n", huge)], stop=0.2)
    proc = _cli("run", "--ssp", str(endless), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and "has more than 10000 entries" in proc.stderr, proc.stderr
    twice = write_ssp(tmp_path / "twice.ssp", {"a": (fmu, TYPED, {}), "b": (fmu, TYPED, {})},
                      [("a", "ticks", "b", "n", integer.replace('source="3" target="30"', 'source="1" target="3"'))],
                      stop=0.2)
    proc = _cli("run", "--ssp", str(twice), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and "maps 1 twice" in proc.stderr, proc.stderr
    wrong = write_ssp(tmp_path / "wrong.ssp", {"a": (fmu, TYPED, {}), "b": (fmu, TYPED, {})},
                      [("a", "ticks", "b", "n", boolean)], stop=0.2)
    proc = _cli("run", "--ssp", str(wrong), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and "joins Integers through a BooleanMappingTransformation" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_run_gives_the_tracking_metrics_of_our_controller_driving_any_plant(built, tmp_path):
    """carcosim run on the car of C driven by IsmcController.fmu (instances car and ismc): metrics.json holds the
    paper's tracking metrics, read from the controller's measured position and its outputs, and names the
    controller; they agree with the run's own columns. Without the controller's outputs among the connectors,
    the run says which are missing and writes no metrics."""
    ssp = _drive(tmp_path, built["native"]["IsmcController"], foreign_fmus.car(tmp_path, "Car", 2))
    out = tmp_path / "out"
    proc = _cli("run", "--ssp", str(ssp), "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ismc (IsmcController.fmu) tracking the plant it measures" in proc.stdout, proc.stdout
    figures = json.loads((out / "metrics.json").read_text())
    cols = read_results(out)
    e = np.hypot(cols["ismc.x"] - cols["ismc.x_r"], cols["ismc.y"] - cols["ismc.y_r"])
    assert figures["controller"] == "ismc" and figures["final_position_error_m"] == float(e[-1])
    assert figures["peak_position_error_whole_run_m"] == float(np.max(e)) and figures["units"]["rms_position_error_m"]
    # a sweep of this system records the same tracking metrics in each row (the car's default wheelbase is 1 m)
    spec = 'name = "wb"\nmetrics = ["car.px"]\n[vary]\n"car.wheelbase" = { grid = [1, 1.5] }\n'
    (tmp_path / "spec.toml").write_text(spec)
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "sweep", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = list(csv.DictReader((tmp_path / "sweep" / "runs.csv").open()))
    assert [r["car.wheelbase"] for r in rows] == ["1.0", "1.5"] and all(r["status"] == "ok" for r in rows)
    for key in ("rms_position_error_m", "final_position_error_m", "chattering_u2_per_s"):
        assert float(rows[0][key]) == figures[key] and float(rows[1][key]) != figures[key], key
    assert float(rows[0]["car.px_final"]) == float(cols["car.px"][-1])
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert summary["objective"] == "rms_position_error_m" and "car.px_final" in summary["metrics"]
    with zipfile.ZipFile(ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode().replace(
            '<ssd:Connector name="s1" kind="output"><ssc:Real/></ssd:Connector>', "")
    fewer = tmp_path / "fewer.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(fewer, "w") as w:
        for item in z.infolist():
            w.writestr(item, ssd if item.filename == "SystemStructure.ssd" else z.read(item))
    proc = _cli("run", "--ssp", str(fewer), "--out", str(tmp_path / "fewer"), "--quiet")
    assert proc.returncode == 0 and "no tracking metrics: the system records no ismc.s1" in proc.stdout, proc.stdout
    assert not (tmp_path / "fewer" / "metrics.json").exists()


@pytest.mark.slow
def test_the_readmes_worked_example_runs_as_written(built, tmp_path):
    """README, "Running your own system": its SystemStructure.ssd, zipped with the car of tests/data/car and our
    controller, and its commands, as written."""
    import re
    import shlex

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Running your own system", 1)[1].split("\n## ", 1)[0]
    ssd = re.search(r"```xml\n(.*?)```", section, re.S).group(1)
    commands = [line.split("#")[0].strip() for line in re.search(r"```bash\n(.*?)```", section, re.S).group(1)
                .splitlines() if line.strip()]
    with zipfile.ZipFile(tmp_path / "drive.ssp", "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.write(foreign_fmus.car(tmp_path, "Car", 2), "resources/Car.fmu")
        z.write(built["native"]["IsmcController"], "resources/IsmcController.fmu")
    for command in commands:
        argv = shlex.split(command)
        assert argv[0] == "carcosim"
        proc = _cli(*argv[1:], cwd=tmp_path)
        assert proc.returncode == 0, (command, proc.stdout, proc.stderr)
    figures = json.loads((tmp_path / "drive" / "metrics.json").read_text())
    assert figures["controller"] == "ismc"
    assert {p.name for p in (tmp_path / "drive").glob("*.png")} == {"car.png", "ismc.png"}
    assert json.loads((tmp_path / "drive" / "run.json").read_text())["parameters"] == {"car": {"wheelbase": 1.2}}




def test_a_scenario_file_of_any_system_declares_checks_on_any_variable(tmp_path, blocks):
    """A TOML scenario of the loop system: its values ([set]), its clock, and checks on its variables: bounds, a
    final value within a tolerance, agreement with a reference CSV (the loop written here) within a tolerance.
    They pass, they fail where they should (naming the first time out and by how much), and 'carcosim check'
    evaluates them again from run.json."""
    ssp = _loop_system(tmp_path, blocks, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    t, x = (a.tolist() for a in _gs_loop()[:2])
    ref = tmp_path / "ref.csv"
    ref.write_text("time,dq.x\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(t, x, strict=True)))
    shifted = tmp_path / "shifted.csv"
    shifted.write_text("time,x\n" + "".join(f"{a!r},{b + (1e-3 if a > 0.5 else 0)!r}\n"
                                            for a, b in zip(t, x, strict=True)))
    scenario = tmp_path / "loop.toml"
    scenario.write_text(f'''name = "loop"
step = 0.01
stop = 1.0
[set]
"ft.k" = -0.5
[[check]]
variable = "dq.x"
min = -0.1
max = 0.0
[[check]]
variable = "dq.x"
final = {x[-1]!r}
tolerance = 1e-12
[[check]]
variable = "dq.x"
reference = "ref.csv"
tolerance = 1e-12
[[check]]
variable = "dq.x"
reference = "shifted.csv"
column = "x"
tolerance = 1e-6
[[check]]
variable = "ft.x"
min = -0.1
''')
    out = tmp_path / "out"
    proc = _cli("run", str(scenario), "--ssp", str(ssp), "--out", str(out), "--quiet")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "2 of 8 FAILED (reference dq.x (2), bounds ft.x" in proc.stdout, proc.stdout  # the second of its kind
    checks = {(c["name"], i): c for i, c in enumerate(json.loads((out / "checks.json").read_text()))}
    by_index = [c for _k, c in sorted(checks.items(), key=lambda kv: kv[0][1])]
    assert [c["pass"] for c in by_index] == [True, True, True, True, True, True, False, False]
    shifted_check, ft_bounds = by_index[6], by_index[7]
    assert shifted_check["first_outside_s"] == 0.51 and abs(shifted_check["value"] - 1e-3) < 1e-12
    assert ft_bounds["first_outside_s"] == 0.0 and ft_bounds["value"][0] == -0.125  # -0.5 (3 x + 0.25) at x = 0
    again = _cli("check", str(out))
    assert again.returncode == 1 and again.stdout.count("FAIL") == 2 and again.stdout.count("PASS") == 6, again.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[[check]]\nvariable = "dq.nothing"\nmax = 1\n')
    proc = _cli("run", str(bad), "--ssp", str(ssp), "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and "'dq.nothing' is not recorded" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()


def test_a_parameter_set_file_binding_gives_libcosims_values(tmp_path, blocks):
    """The other form of binding: ft's k from an .ssv in the archive (libcosim applies it too)."""
    pytest.importorskip("libcosimpy")
    ssp = _loop_system(tmp_path, blocks, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    ssv = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/'
           'SystemStructureParameterValues" version="1.0" name="set"><ssv:Parameters><ssv:Parameter name="k">'
           '<ssv:Real value="-1.5"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>\n')
    filed = tmp_path / "filed.ssp"
    with zipfile.ZipFile(ssp) as z, zipfile.ZipFile(filed, "w") as w:
        for item in z.infolist():
            data = z.read(item)
            if item.filename == "SystemStructure.ssd":
                text = data.decode()
                cut = text.index("<ssd:ParameterBindings>", text.index('name="ft"'))
                end = text.index("</ssd:ParameterBindings>", cut) + len("</ssd:ParameterBindings>")
                data = (text[:cut] + '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/ft.ssv"/>'
                        '</ssd:ParameterBindings>' + text[end:]).encode()
            w.writestr(item, data)
        w.writestr("resources/ft.ssv", ssv)
    system = read_system(filed)
    try:
        assert system.component("ft").parameters == {"k": -1.5}
    finally:
        system.close()
    cols = _run(filed)
    theirs = _libcosim(filed, 100, [("dq", "x"), ("ft", "x")])
    assert np.max(np.abs(theirs[:, 0] - cols["dq.x"][1:])) <= 1e-12
    assert np.max(np.abs(theirs[:, 1] - cols["ft.x"][1:])) <= 1e-12
    assert np.array_equal(cols["ft.x"][1:], -1.5 * cols["ft.u"][:-1])  # Jacobi: k times the input set a step before


@pytest.mark.slow
def test_validate_judges_the_units_as_the_run_does(built, tmp_path):
    """carcosim validate passes the car of degrees driven by the controller of radians (the units convert), and
    fails the system whose unit is unknown with the message the run refuses it with."""
    drive = _drive(tmp_path, built["native"]["IsmcController"], foreign_fmus.car(tmp_path, "Car", 2))
    proc = _cli("validate", str(drive), "--no-smoke", "--json")
    [checks] = json.loads(proc.stdout).values()
    units = next(c for c in checks if c["check"] == "units")
    assert proc.returncode == 0 and units["status"] == "pass", checks
    folder = tmp_path / "unknown"
    folder.mkdir()
    blocks = {("integrator", 2): foreign_fmus.build(folder, "I", edit=foreign_fmus.outputs_on_states_only),
              ("gain", 2): foreign_fmus.build(folder, "G", defines=["GAIN"], edit=foreign_fmus.gain)}
    bad = _loop_system(folder, blocks, units={"m": {"m": 1}}, xu_units=("km", "m"))
    proc = _cli("validate", str(bad), "--no-smoke", "--json")
    [checks] = json.loads(proc.stdout).values()
    units = next(c for c in checks if c["check"] == "units")
    run = _cli("run", "--ssp", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    said = "connection dq.x -> ft.u: unknown unit 'km'"
    assert proc.returncode == 1 and units["status"] == "fail" and said in units["detail"], checks
    assert run.returncode == 2 and said in run.stderr, run.stderr


_LOOP_SWEEP = """
name = "loop"
samples = 3
seed = 7
base = "base.toml"
[vary]
"dq.k" = { uniform = [1.0, 3.0] }
[modes.soft]
"ft.k" = -0.5
[modes.hard]
"ft.k" = -2
"""


def _loop_sweep(tmp_path, blocks, text=_LOOP_SWEEP, base='[[check]]\nvariable = "ft.x"\nmin = -0.2\n'):
    ssp = _loop_system(tmp_path, blocks, 2, 3, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    (tmp_path / "spec.toml").write_text(text)
    (tmp_path / "base.toml").write_text(base)
    return ssp


def test_a_sweep_of_any_system_gives_each_run_the_values_of_a_loop_written_here(tmp_path, blocks):
    """carcosim sweep --ssp on a system of others' FMUs (an integrator of FMI 2.0 in a loop with a gain of FMI 3.0):
    every parameter of any component varied (a distribution on dq.k, a mode on ft.k given as a whole number to a
    Real), a base scenario file of the system declaring a check. Each row's final, smallest and largest values
    are the bits of the Gauss-Seidel loop written here with the row's values; the declared check passes where
    ft.x stays above -0.2 (soft) and fails where it does not (hard); the summary measures dq.k's influence on
    the first metric; a second command resumes."""
    ssp = _loop_sweep(tmp_path, blocks)
    out = tmp_path / "out"
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", str(out), "--workers", "2", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [r["run"] for r in rows] == [f"000{i}-{m}" for i in range(3) for m in ("soft", "hard")]
    assert len({r["dq.k"] for r in rows}) == 3  # a realization's modes share its draw
    for r in rows:
        k_ft = {"soft": -0.5, "hard": -2.0}[r["mode"]]
        _t, xs, ys = _gs_loop(k_dq=float(r["dq.k"]), k_ft=k_ft)
        assert r["status"] == "ok", r
        assert (float(r["dq.x_final"]), float(r["dq.x_min"]), float(r["dq.x_max"])) == (xs[-1], xs.min(), xs.max())
        assert (float(r["ft.x_final"]), float(r["ft.x_min"]), float(r["ft.x_max"])) == (ys[-1], ys.min(), ys.max())
        assert r["check_bounds_ft.x"] == ("pass" if ys.min() >= -0.2 else "fail") and ys.min() != -0.2
        assert r["checks_pass"] == ("true" if r["check_bounds_ft.x"] == "pass" else "false")
        assert r["check_fmi_calls_ok"] == r["check_all_values_finite"] == r["check_reached_stop_time"] == "pass"
    assert {r["check_bounds_ft.x"] for r in rows} == {"pass", "fail"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["kind"] == "system" and summary["objective"] == "dq.x_final"
    assert list(summary["metrics"]) == ["dq.x_final", "ft.x_final"] and "dq.k" in summary["influence"]
    assert summary["modes"]["hard"]["checks_pass"] == 0 and summary["modes"]["soft"]["checks_pass"] == 3
    assert {p.name for p in out.glob("*.png")} == {"boxplots.png", "scatter.png"}
    again = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", str(out), "--quiet", cwd=tmp_path)
    assert again.returncode == 0 and "0 run(s)" in again.stdout and "6 already done" in again.stdout, again.stdout


@pytest.mark.slow
def test_a_sweep_of_any_system_on_a_dask_cluster_writes_the_local_rows(tmp_path, blocks):
    pytest.importorskip("dask.distributed")
    ssp = _loop_sweep(tmp_path, blocks)
    rows = {}
    for label, where in (("local", ()), ("dask", ("--dask-local", "--workers", "2"))):
        proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", label, "--quiet", *where, cwd=tmp_path)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        rows[label] = [{k: v for k, v in r.items() if k not in ("wall_time_s", "step_loop_s")}
                       for r in csv.DictReader((tmp_path / label / "runs.csv").open())]
    assert rows["local"] == rows["dask"] and len(rows["local"]) == 6


@pytest.mark.parametrize("case", ["unknown", "output", "paper-base", "reference", "metrics", "paper-spec"])
def test_a_sweep_spec_wrong_for_the_system_is_refused_by_name_before_the_folder(tmp_path, blocks, case):
    text = {"unknown": _LOOP_SWEEP.replace('"dq.k" =', '"dq.gain" ='),
            "output": _LOOP_SWEEP.replace('"dq.k" =', '"dq.x" ='),
            "paper-base": _LOOP_SWEEP.replace('base = "base.toml"', 'base = "paper-ismc"'),
            "reference": _LOOP_SWEEP.replace("seed = 7", "seed = 7\nreference_every = 2"),
            "metrics": _LOOP_SWEEP.replace("seed = 7", 'seed = 7\nmetrics = ["ft.nothing"]'),
            "paper-spec": 'name = "p"\n[vary]\n"plant.L" = { uniform = [0.9, 1.1] }\n'}[case]
    ssp = _loop_sweep(tmp_path, blocks, text)
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out", "--quiet", cwd=tmp_path)
    expect = {"unknown": "vary: unknown variable dq.gain", "output": "vary: dq.x is a",
              "paper-base": "starts from a scenario file of that system (.toml)",
              "reference": "reference_every: the monolithic reference is CarIsmc's",
              "metrics": "metrics: 'ft.nothing' is not recorded", "paper-spec": "unknown instance 'plant'"}[case]
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and expect in proc.stderr, proc.stderr
    assert not (tmp_path / "out").exists()


def test_a_sweep_grids_integer_and_boolean_inputs_of_any_system(tmp_path):
    """tests/data/typed/typed.c, a driving b as above: a's unconnected Integer input n and Boolean input enable
    held at each grid point (a uniform draw of an Integer is refused, naming it). a's total after the 20 steps is
    20 n while enable holds, 0 otherwise (derived by hand), and its count of steps does not depend on either."""
    typed = foreign_fmus.typed(tmp_path, "Typed")
    ssp = write_ssp(tmp_path / "typed.ssp", {"a": (typed, TYPED, {}), "b": (typed, TYPED, {})},
                    [("a", "ticks", "b", "n"), ("a", "tock", "b", "enable")], stop=0.2)
    spec = 'name = "typed"\n[vary]\n"a.n" = { grid = [1, 2, 5] }\n"a.enable" = { grid = [false, true] }\n'
    (tmp_path / "spec.toml").write_text(spec)
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = list(csv.DictReader((tmp_path / "out" / "runs.csv").open()))
    assert [(r["a.n"], r["a.enable"]) for r in rows] == [(n, e) for n in ("1", "2", "5") for e in ("false", "true")]
    for r in rows:
        assert r["status"] == "ok" and r["checks_pass"] == "true", r
        assert float(r["a.total_final"]) == (20 * int(r["a.n"]) if r["a.enable"] == "true" else 0), r
        assert float(r["a.ticks_final"]) == 20.0
    (tmp_path / "spec.toml").write_text(spec.replace("grid = [1, 2, 5]", "uniform = [1, 5]"))
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out2", "--quiet", cwd=tmp_path)
    assert proc.returncode == 2 and "a.n is an Integer, which uniform cannot draw" in proc.stderr, proc.stderr


@pytest.mark.parametrize("engine", ["c", "python"])
def test_record_keeps_the_columns_it_selects_with_the_bits_of_a_full_run(tmp_path, blocks, engine):
    """--record PATTERN (repeatable, shell patterns on INSTANCE.VARIABLE): results.csv holds time and the selected
    columns in the system's order, each with the bits of the run that records everything (the exchange still
    carries every value); run.json's units and carcosim check follow the selection. A pattern that selects nothing
    and a declared check on a column left out are refused by name, exit 2, before the folder."""
    ssp = _loop_system(tmp_path, blocks, 2, 3, transform='<ssc:LinearTransformation factor="3" offset="0.25"/>')
    full = _run(ssp, coupling="gauss-seidel", engine=engine)
    out = tmp_path / "out"
    proc = _cli("run", "--ssp", str(ssp), "--out", str(out), "--quiet", "--engine", engine, "--record", "ft.u",
                "--record", "dq.*")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    cols = read_results(out)
    assert list(cols) == ["time", "dq.x", "dq.u", "ft.u"]
    assert all(np.array_equal(cols[c], full[c]) for c in cols)
    assert sorted(json.loads((out / "run.json").read_text())["units"]) == ["dq.u", "dq.x", "ft.u", "time"]
    assert _cli("check", str(out)).returncode == 0
    (tmp_path / "sc.toml").write_text('record = ["ft.*"]\n[[check]]\nvariable = "dq.x"\nmax = 1.0\n')
    for args, said in ((["--record", "ft.y*"], "record 'ft.y*' selects nothing: the system 'anysystem' records dq.x"),
                       (["sc.toml"], "a declared check reads dq.x, which the selection does not record")):
        proc = _cli("run", *args, "--ssp", str(ssp), "--out", str(tmp_path / "no"), "--quiet", cwd=tmp_path)
        assert proc.returncode == 2 and said in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
        assert not (tmp_path / "no").exists()


def test_record_is_refused_on_the_carismc_system(built, tmp_path):
    proc = _cli("run", "--ssp", str(built["ssp"]), "--out", str(tmp_path / "no"), "--record", "plant.x", "--quiet")
    assert proc.returncode == 2 and "--record: the paper's checks and metrics of CarIsmc" in proc.stderr, proc.stderr
    assert not (tmp_path / "no").exists() and "Traceback" not in proc.stderr


def _u_by_hand(t):
    """The input table of the tests below, sampled at t as its rules say (written here, not carcosim's code): 1 held
    before its first row (t = 0.1), linear to 3 at t = 0.5, an event there (two rows: -2 from t = 0.5 on), linear to 0
    at t = 1, held after."""
    if t <= 0.1:
        return 1.0
    if t < 0.5:
        return 1.0 + ((t - 0.1) / (0.5 - 0.1)) * (3.0 - 1.0)
    if t < 1.0:
        return -2.0 + ((t - 0.5) / (1.0 - 0.5)) * (0.0 - -2.0)
    return 0.0


_U_TABLE = "time,{name}\n0.1,1\n0.5,3\n0.5,-2\n1.0,0\n"


@pytest.mark.parametrize("engine", ["c", "python"])
@pytest.mark.parametrize("given", ["component", "system"])
def test_an_input_table_drives_an_input_nothing_else_drives(tmp_path, blocks, engine, given):
    """--input CSV: an integrator's free input u (named dq.u, or through an input connector of the system, drive ->
    dq.u) takes the table's values at each communication point, interpolated linearly, right-continuous at the event;
    dq.x is then the Euler sum written here (foreign.c: x += h k u) to the bit, and the gain fed by it follows in the
    same step (Gauss-Seidel). run.json names the table and what it drives."""
    comps = {"dq": (blocks["integrator", 2], XU, {"k": 2.0}), "ft": (blocks["gain", 3], XU, {"k": -0.5})}
    own = [connector("drive", "input")] if given == "system" else []
    links = [("dq", "x", "ft", "u")] + ([(None, "drive", "dq", "u")] if given == "system" else [])
    ssp = write_ssp(tmp_path / "in.ssp", comps, links, system_connectors=own, step=0.01, stop=1.2)
    table = tmp_path / "u.csv"
    table.write_text(_U_TABLE.format(name="drive" if given == "system" else "dq.u"))
    out = tmp_path / "out"
    proc = _cli("run", "--ssp", str(ssp), "--out", str(out), "--input", str(table), "--engine", engine, "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    cols = read_results(out)
    u = np.array([_u_by_hand(0.0 + n * 0.01) for n in range(121)])
    x = [0.0]
    for n in range(120):
        x.append(x[-1] + 0.01 * 2.0 * u[n])
    assert np.array_equal(cols["dq.u"], u) and np.array_equal(cols["dq.x"], np.array(x))
    assert np.array_equal(cols["ft.x"], -0.5 * cols["dq.x"])
    record = json.loads((out / "run.json").read_text())["input_table"]
    assert record["file"] == str(table) and record["drives"] == [f"{'drive' if given == 'system' else 'dq.u'} -> dq.u"]


def test_an_input_table_holds_integer_and_boolean_inputs(tmp_path):
    """typed.c's free inputs n (an Integer) and enable (a Boolean) from a table: each holds the value of the last row
    at or before t_n, so the total after step N is the sum of n over the enabled steps before N (derived here)."""
    typed = foreign_fmus.typed(tmp_path, "Typed")
    ssp = write_ssp(tmp_path / "typed.ssp", {"a": (typed, TYPED, {}), "b": (typed, TYPED, {})},
                    [("a", "ticks", "b", "n"), ("a", "tock", "b", "enable")], stop=0.2)
    table = tmp_path / "in.csv"
    table.write_text("time,a.n,a.enable\n0,2,1\n0.055,-3,1\n0.1,7,0\n0.15,1,1\n")
    proc = _cli("run", "--ssp", str(ssp), "--out", str(tmp_path / "out"), "--input", str(table), "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    cols = read_results(tmp_path / "out")
    n = [2 if t < 0.055 else -3 if t < 0.1 else 7 if t < 0.15 else 1 for t in (k * 0.01 for k in range(21))]
    enable = [0 if 0.1 <= k * 0.01 < 0.15 else 1 for k in range(21)]
    total = np.concatenate([[0.0], np.cumsum(np.array(n) * np.array(enable))[:-1]])
    assert np.array_equal(cols["a.n"], n) and np.array_equal(cols["a.enable"], enable)
    assert np.array_equal(cols["a.total"], total)


@pytest.mark.parametrize("case", ["driven", "unknown", "back", "nan", "boolean", "twice", "carcosim"])
def test_a_wrong_input_table_is_refused_by_name_before_the_folder(tmp_path, blocks, built, case):
    comps = {"dq": (blocks["integrator", 2], XU, {"k": 2.0}), "ft": (blocks["gain", 3], XU, {"k": -0.5})}
    ssp = write_ssp(tmp_path / "in.ssp", comps, [("dq", "x", "ft", "u")],
                    system_connectors=[connector("drive", "input")])
    text, said = {"driven": ("time,ft.u\n0,1\n", "ft.u is driven by the connection dq.x -> ft.u"),
                  "unknown": ("time,dq.v\n0,1\n", "column 'dq.v' is neither an input of the system"),
                  "back": ("time,dq.u\n0,1\n0.5,2\n0.4,3\n", "time goes back in data row 3"),
                  "nan": ("time,dq.u\n0,1\n0.5,nan\n", "dq.u is not finite in data row 2"),
                  "boolean": ("time,a.enable\n0,1\n0.1,2\n", "a.enable = 2.0 in data row 2 is not 0 or 1 (a Boolean)"),
                  "twice": ("time,dq.u,dq.u\n0,1,2\n", "the column 'dq.u' is named twice"),
                  "carcosim": ("time,plant.v\n0,1\n", "--input: CarIsmc")}[case]
    if case == "boolean":  # typed.c's Boolean input enable given 2
        typed = foreign_fmus.typed(tmp_path, "Typed")
        ssp = write_ssp(tmp_path / "typed.ssp", {"a": (typed, TYPED, {}), "b": (typed, TYPED, {})},
                        [("a", "ticks", "b", "n"), ("a", "tock", "b", "enable")], stop=0.2)
    (tmp_path / "in.csv").write_text(text)
    target = built["ssp"] if case == "carcosim" else ssp
    proc = _cli("run", "--ssp", str(target), "--out", str(tmp_path / "no"), "--input", str(tmp_path / "in.csv"))
    assert proc.returncode == 2 and said in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "no").exists()


def test_a_sweeps_base_scenario_gives_an_input_table_and_its_rows_depend_on_it(tmp_path, blocks):
    """A sweep of any system whose base scenario names an input table: each run's integrator sums the table's
    values (the Euler sum written here, with the run's k); a changed table is another model, so the folder
    refuses to resume into it, naming it."""
    comps = {"dq": (blocks["integrator", 2], XU, {"k": 2.0}), "ft": (blocks["gain", 3], XU, {"k": -0.5})}
    ssp = write_ssp(tmp_path / "in.ssp", comps, [("dq", "x", "ft", "u")], step=0.01, stop=1.2)
    (tmp_path / "u.csv").write_text(_U_TABLE.format(name="dq.u"))
    (tmp_path / "base.toml").write_text('input = "u.csv"\n')
    (tmp_path / "spec.toml").write_text('name = "in"\nbase = "base.toml"\nmetrics = ["dq.x"]\n'
                                        '[vary]\n"dq.k" = { grid = [1, 3] }\n')
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    u = [_u_by_hand(0.0 + n * 0.01) for n in range(121)]
    for r in csv.DictReader((tmp_path / "out" / "runs.csv").open()):
        x = 0.0
        for n in range(120):
            x = x + 0.01 * float(r["dq.k"]) * u[n]
        assert float(r["dq.x_final"]) == x, r
    (tmp_path / "u.csv").write_text(_U_TABLE.format(name="dq.u").replace("0.5,3", "0.5,4"))
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out", "--quiet", cwd=tmp_path)
    assert proc.returncode == 2 and "made with another input table" in proc.stderr, proc.stderr


def test_a_resume_refuses_rows_whose_sampled_values_were_edited(tmp_path, blocks):
    """Issue 40 (low): a resumed runs.csv whose line holds another value than the spec draws for its realization (a
    hand edit, or rows of another sweep under this one's record) is refused, naming the line, the run and the value;
    before, the sweep resumed and summarized them as its own."""
    ssp = _loop_sweep(tmp_path, blocks)
    assert _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out", "--quiet", cwd=tmp_path).returncode == 0
    runs = tmp_path / "out" / "runs.csv"
    lines = runs.read_text().splitlines(True)
    cells = lines[3].split(",")  # 0001-soft
    at = lines[0].split(",").index("dq.k")
    drawn = cells[at]
    cells[at] = repr(float(drawn) + 0.5)
    runs.write_text("".join(lines[:3] + [",".join(cells)] + lines[4:]))
    proc = _cli("sweep", "spec.toml", "--ssp", str(ssp), "--out", "out", "--quiet", cwd=tmp_path)
    said = f"runs.csv line 4: run 0001-soft has dq.k = {cells[at]} where this sweep draws {drawn} for realization 1"
    assert proc.returncode == 2 and said in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_the_input_tables_bound_counts_every_column_it_samples(monkeypatch):
    """MAX_INPUT_VALUES bounds the values a run samples over all of a table's columns (each column within it alone
    is not enough), and a column counts once per kind of input it drives."""
    from carcosim.cosim import inputs
    from carcosim.errors import OverrideError

    table = inputs.InputTable("t.csv", np.array([0.0, 1.0]), {"a": np.array([0.0, 1.0]), "b": np.array([1.0, 0.0])})
    monkeypatch.setattr(inputs, "MAX_INPUT_VALUES", 150)
    inputs.check_input_table(table, [("a", "Real")], 99)  # 100 values
    inputs.check_input_table(table, [("a", "Real"), ("a", "Real")], 99)  # the same pair once
    for pairs in ([("a", "Real"), ("b", "Real")], [("a", "Real"), ("a", "Integer")]):
        with pytest.raises(OverrideError, match="2 inputs x 100 steps are more than the 150"):
            inputs.check_input_table(table, pairs, 99)
    sampled = inputs.sample_inputs(table, [("a", "Real"), ("b", "Boolean")], 0.0, 0.5, 2)
    assert np.array_equal(sampled["a", "Real"], [0.0, 0.5, 1.0]) and np.array_equal(sampled["b", "Boolean"], [1, 1, 0])
