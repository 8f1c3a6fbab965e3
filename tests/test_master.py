"""The master and the SSP: equality with the reference, agreement with libcosim, clock, errors, determinism."""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from carcosim.cosim import RunSettings, run_scenario
from carcosim.reference import simulate_sampled
from carcosim.io.results import read_results
from carcosim.scenarios import BUILTIN
from carcosim.ssp import source_files
from carcosim.system import parameter_sets

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def gs_run(built, tmp_path_factory):
    out = tmp_path_factory.mktemp("gs")
    res = run_scenario(BUILTIN["paper-ismc"], built["ssp"], out)
    return res, read_results(out)


def test_gauss_seidel_gives_the_references_bits_in_every_column(gs_run):
    """The master's Gauss-Seidel over the FMUs and the sampled reference are one computation (the same core
    functions in the same order, the same clock): every one of the 21 columns has the same bits, read back from
    results.csv (repr round-trips a double), for both reference engines."""
    _res, r = gs_run
    for engine in ("c", "python"):
        ref = simulate_sampled(BUILTIN["paper-ismc"], engine=engine)
        assert list(r) == list(ref) and len(ref) == 21
        differ = [k for k in ref if not np.array_equal(r[k], ref[k])]
        assert not differ, (engine, differ)


def test_clock_ends_exactly_at_stop_time(gs_run):
    _res, r = gs_run
    assert len(r["time"]) == 20001
    assert r["time"][-1] == 20.0
    assert np.array_equal(r["time"], np.arange(20001) * 1e-3)


def test_two_runs_write_identical_files(built, tmp_path, gs_run):
    res, _ = gs_run
    run_scenario(BUILTIN["paper-ismc"], built["ssp"], tmp_path)
    assert (tmp_path / "results.csv").read_bytes() == res.results_path.read_bytes()


@pytest.mark.slow
def test_libcosim_runs_the_ssp_as_is_and_agrees_with_jacobi(fmus, tmp_path, gs_run):
    pytest.importorskip("libcosimpy")
    from systems import libcosim_values

    xy = libcosim_values(fmus["ssp"], 20000, [("plant", "x"), ("plant", "y")])
    run_scenario(BUILTIN["paper-ismc"], fmus["ssp"], tmp_path, RunSettings(coupling="jacobi"))
    j = read_results(tmp_path)
    assert np.max(np.abs(xy[:, 0] - j["plant.x"][1:])) <= 1e-9
    assert np.max(np.abs(xy[:, 1] - j["plant.y"][1:])) <= 1e-9
    _res, gs = gs_run
    # Gauss-Seidel and Jacobi are different sampled-data loops: the difference is real (reported, not hidden)
    assert np.max(np.abs(gs["plant.y"] - j["plant.y"])) > 1e-6


def test_fmpy_read_ssd_validates_the_ssd_and_the_ssp(built, tmp_path):
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(built["ssp"]), validate=True)
    assert {e.name for e in ssd.system.elements} == {"controller", "plant"}
    assert len(ssd.system.connections) == 6
    # read_ssd opens archives only; the committed .ssd and .ssv files go through the same schema validation
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    validate_tree(etree.parse(str(ROOT / "ssp" / "SystemStructure.ssd")).getroot(), "SystemStructureDescription.xsd")
    for ssv in sorted((ROOT / "ssp" / "parameters").glob("*.ssv")):
        validate_tree(etree.parse(str(ssv)).getroot(), "SystemStructureParameterValues.xsd")


def test_committed_ssp_sources_match_the_scenarios():
    for rel, text in source_files(parameter_sets()).items():
        assert (ROOT / "ssp" / rel).read_text(encoding="utf-8") == text, rel


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "carcosim.cli", *args], capture_output=True, text=True, cwd=cwd)


def _rewrite(src, dst, edit=None, drop=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename == drop:
                continue
            data = zin.read(item)
            if edit and item.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return dst


@pytest.mark.parametrize("case,make,expect", [
    ("not-a-zip", lambda s, d: (d.write_text("hello"), d)[1], "not an SSP archive"),
    ("no-ssd", lambda s, d: _rewrite(s, d, drop="SystemStructure.ssd"), "no SystemStructure.ssd"),
    ("missing-fmu", lambda s, d: _rewrite(s, d, drop="resources/CarPlant.fmu"), "resources/CarPlant.fmu"),
    ("unknown-connector", lambda s, d: _rewrite(s, d, edit=lambda t: t.replace(
        'endElement="controller" endConnector="theta"', 'endElement="controller" endConnector="heading"')),
        "no connector 'heading'"),
    ("type-mismatch", lambda s, d: _rewrite(s, d, edit=lambda t: t.replace(
        '<ssd:Connector name="u1" kind="input"><ssc:Real unit="m/s"/>',
        '<ssd:Connector name="u1" kind="input"><ssc:Integer/>')), "type mismatch"),
])
def test_malformed_ssp_gets_a_clear_error(built, tmp_path, case, make, expect):
    bad = make(built["ssp"], tmp_path / f"{case}.ssp")
    out = tmp_path / "out"
    proc = _cli("run", "paper-ismc", "--ssp", str(bad), "--out", str(out), "--quiet")
    assert proc.returncode == 2
    assert expect in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (out / "results.csv").exists()


@pytest.mark.slow
@pytest.mark.parametrize("override,expect", [
    ("robot.L=1", "unknown instance 'robot'"),
    ("plant.wheelbase=1", "plant has no parameter 'wheelbase'"),
    ("controller.ismc=maybe", "is a Boolean"),
    ("plant.substeps=2.5", "is an Integer"),
    ("plant.L=abc", "is a Real"),
    ("plant.L=0", "plant.L must be > 0"),
    ("controller.tf=-1", "tf must be > t0"),
    ("plantL", "INSTANCE.PARAM=VALUE"),
])
def test_bad_override_gets_a_clear_error(built, tmp_path, override, expect):
    proc = _cli("run", "paper-ismc", "--ssp", str(built["ssp"]), "--out", str(tmp_path), "--set", override, "--quiet")
    assert proc.returncode == 2, proc.stderr
    assert expect in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "results.csv").exists()


def test_failure_keeps_partial_results_marked_incomplete(built, tmp_path):
    """A perturbation so large that the control law overflows a few steps in: the error names the instance, call
    and time; the rows computed so far are kept as results.incomplete.csv."""
    from carcosim.errors import SimulationError
    from carcosim.scenarios import apply_overrides

    sc = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a1", 1e250), ("plant", "f1", 1.0)])
    with pytest.raises(SimulationError) as e:
        run_scenario(sc, built["ssp"], tmp_path)
    assert e.value.instance in ("plant", "controller")
    assert "fmi2" in str(e.value) and "t = " in str(e.value)
    assert not (tmp_path / "results.csv").exists()
    partial = read_results(tmp_path / "results.incomplete.csv")
    assert 0 < len(partial["time"]) < 20001


def test_memory_run_equals_the_csv_run_and_timing_counts_every_call(built, gs_run):
    _res, csv_cols = gs_run
    res = run_scenario(BUILTIN["paper-ismc"], built["ssp"], None, RunSettings(timed=True))
    assert res.results_path is None
    assert list(res.columns) == list(csv_cols)
    for name, values in csv_cols.items():
        assert np.array_equal(res.columns[name], values), name
    n = BUILTIN["paper-ismc"].n_steps
    for inst in ("plant", "controller"):
        assert res.call_times[(inst, "fmi2DoStep")][1] == n
        assert res.call_times[(inst, "fmi2SetReal")][1] >= n + 1
        assert res.call_times[(inst, "fmi2GetReal")][1] >= n + 1
    assert 0 < res.time_in_fmus < res.loop_time <= res.wall_time


def test_a_run_made_through_the_library_can_be_checked(built, tmp_path):
    from carcosim.analysis import check_dir

    run_scenario(BUILTIN["paper-ismc"], built["ssp"], tmp_path / "lib", RunSettings(stop=2.0, coupling="jacobi"))
    checks = check_dir(tmp_path / "lib")
    assert checks and {c["name"] for c in checks} >= {"fmi_calls_ok"}
    meta = json.loads((tmp_path / "lib" / "run.json").read_text())
    assert (meta["coupling"], meta["stop"]) == ("jacobi", 2.0)


def test_an_ssp_bound_to_paper_vc_runs_paper_vc_when_no_scenario_is_named(built, tmp_path):
    """The .ssp's own bindings take effect: rebound to paper-vc (and a 3 s experiment), 'carcosim run' with no
    scenario runs v_c alone, to the same bits as 'carcosim run paper-vc --stop 3'; --set still applies on top."""
    bound = tmp_path / "vc.ssp"
    with zipfile.ZipFile(built["ssp"]) as zin, zipfile.ZipFile(bound, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b"resources/paper-ismc.", b"resources/paper-vc.").replace(
                    b'stopTime="20.0"', b'stopTime="3.0"')
            zout.writestr(item, data)
    cli = [sys.executable, "-m", "carcosim.cli", "run", "--ssp", str(bound), "--quiet"]
    for args, out in (([], "own"), (["paper-vc", "--stop", "3"], "named"), (["--set", "controller.ismc=true"], "set")):
        proc = subprocess.run(cli[:4] + args + cli[4:] + ["--out", str(tmp_path / out)], capture_output=True,
                              text=True, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    own, named, with_set = (read_results(tmp_path / k) for k in ("own", "named", "set"))
    assert len(own["time"]) == 3001
    assert (tmp_path / "own" / "results.csv").read_bytes() == (tmp_path / "named" / "results.csv").read_bytes()
    assert json.loads((tmp_path / "own" / "run.json").read_text())["scenario"] == "paper-vc"
    assert not np.array_equal(own["controller.s1"], with_set["controller.s1"])  # ISMC switched back on


def test_a_failed_run_into_the_folder_of_a_good_one_leaves_no_file_of_it(built, tmp_path):
    """A run owns its folder: the second run (which fails) removes the first one's files before it writes; the
    folder then holds the failed run alone, and run.json says it failed, why and when."""
    from carcosim.analysis import check_dir, evaluate_run
    from carcosim.errors import ResultError, SimulationError
    from carcosim.scenarios import apply_overrides

    out = tmp_path / "run"
    good = BUILTIN["paper-ismc"].with_settings(stop=1.0)
    run_scenario(good, built["ssp"], out)
    evaluate_run(out, good)
    (out / "notes.txt").write_text("the user's own file")
    assert {p.name for p in out.iterdir()} >= {"results.csv", "run.json", "metrics.json", "checks.json"}
    bad = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a1", 1e250), ("plant", "f1", 1.0)])
    with pytest.raises(SimulationError):
        run_scenario(bad, built["ssp"], out)
    assert {p.name for p in out.iterdir()} == {"results.incomplete.csv", "run.json", "notes.txt"}
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "failed" and "fmi2" in meta["failure"]["error"] and meta["failure"]["time"] > 0
    assert meta["parameters"]["plant"]["a1"] == 1e250  # the record of the failed run, not of the first one
    with pytest.raises(ResultError, match="the run failed"):
        check_dir(out)


def test_runs_that_share_a_system_and_reuse_wrappers_give_a_fresh_processs_bits(fmus, tmp_path):
    """A sweep's worker reads its .ssp once and reuses fmpy's wrappers of closed instances (each run still
    instantiates afresh): the columns of a run after others in the same process, on the same System, are those of
    the same run in a process of its own; and the second run did take the first one's wrappers."""
    import fmpy.fmi2

    from carcosim.ssp import read_system

    made = []
    init = fmpy.fmi2.FMU2Slave.__init__

    def counted(self, *args, **kwargs):  # fmpy's wrapper of an FMU, made by carcosim's master
        made.append(kwargs.get("instanceName"))
        init(self, *args, **kwargs)

    sc = BUILTIN["paper-ismc"].with_settings(stop=1.0)
    other = BUILTIN["paper-vc"].with_settings(stop=0.5)
    code = ("import sys, numpy as np\nfrom carcosim.cosim import run_scenario\nfrom carcosim.scenarios import BUILTIN\n"
            "cols = run_scenario(BUILTIN['paper-ismc'].with_settings(stop=1.0), sys.argv[1]).columns\n"
            "np.save(sys.argv[2], np.column_stack(list(cols.values())))\n")
    subprocess.run([sys.executable, "-c", code, str(fmus["ssp"]), str(tmp_path / "fresh.npy")], check=True,
                   timeout=300)
    fresh = np.load(tmp_path / "fresh.npy")
    system = read_system(fmus["ssp"])
    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(fmpy.fmi2.FMU2Slave, "__init__", counted)
            first = run_scenario(sc, system)
            run_scenario(other, system)
            again = run_scenario(sc, system)
    finally:
        system.close()
    for res in (first, again):
        assert np.column_stack(list(res.columns.values())).tobytes() == fresh.tobytes()
    # three runs of two instances: at most one wrapper made for each (none if an earlier test of this process left
    # them to reuse), not one per run
    assert sorted(made) in ([], ["controller"], ["plant"], ["controller", "plant"]), made
