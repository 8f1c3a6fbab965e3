"""Checks that can fail, scenario files, and the CLI's result commands."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from carcosim.io.results import read_results


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "carcosim.cli", *args], capture_output=True, text=True, cwd=cwd)


@pytest.mark.slow
def test_check_passes_on_untouched_and_fails_on_perturbed_result(built, tmp_path):
    out = tmp_path / "run"
    proc = _cli("run", "nominal", "--ssp", str(built["ssp"]), "--out", str(out), "--quiet", "--stop", "10")
    assert proc.returncode == 0, proc.stderr
    checks = json.loads((out / "checks.json").read_text())
    assert all(c["pass"] for c in checks)
    assert _cli("check", str(out)).returncode == 0
    text = (out / "results.csv").read_text().splitlines()
    header = text[0].split(",")
    ix = header.index("plant.x")
    row = text[5000].split(",")
    row[ix] = repr(float(row[ix]) + 1e-4)
    text[5000] = ",".join(row)
    (out / "results.csv").write_text("\n".join(text) + "\n")
    proc = _cli("check", str(out))
    assert proc.returncode == 1
    assert "FAIL agrees_with_reference" in proc.stdout


@pytest.mark.slow
def test_scenario_file_with_override_differs_where_it_should(built, tmp_path):
    spec = tmp_path / "heavy.toml"
    spec.write_text('base = "paper-ismc"\nstop = 10.0\n[set]\n"plant.a3" = 0.3\n')
    a, b = tmp_path / "a", tmp_path / "b"
    assert _cli("run", str(spec), "--ssp", str(built["ssp"]), "--out", str(a), "--quiet").returncode == 0
    assert _cli("run", "paper-ismc", "--stop", "10", "--ssp", str(built["ssp"]), "--out", str(b),
                "--quiet").returncode == 0
    ra, rb = read_results(a), read_results(b)
    assert np.array_equal(ra["controller.x_r"], rb["controller.x_r"])  # same plan
    assert np.max(np.abs(ra["plant.theta"] - rb["plant.theta"])) > 1e-3  # stronger heading perturbation


def test_bad_scenario_name_and_file(tmp_path):
    proc = _cli("reference", "paper-ismcc", "--out", str(tmp_path))
    assert proc.returncode == 2 and "unknown scenario 'paper-ismcc'" in proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "paper-ismc"\n[set]\n"plant.L" = 0.0\n')
    proc = _cli("reference", str(bad), "--out", str(tmp_path))
    assert proc.returncode == 2 and "plant.L must be > 0" in proc.stderr and "Traceback" not in proc.stderr
    proc = _cli("reference", str(tmp_path / "missing.toml"), "--out", str(tmp_path))
    assert proc.returncode == 2 and "does not exist" in proc.stderr
    assert not (tmp_path / "results.csv").exists()


@pytest.mark.slow
@pytest.mark.xdist_group("demo")  # one demo per test run (conftest.demo_run)
def test_demo_writes_plots_metrics_checks_and_a_verdict_per_claim(demo_run):
    from carcosim.analysis import CLAIMS

    out, proc = demo_run
    assert proc.returncode == 0, proc.stderr
    report = (out / "report.md").read_text()
    assert "\n### Sweep `tiny`: 4 runs" in report and "(sweep-tiny/runs.csv)" in report  # under ## Robustness
    levels = [len(line) - len(line.lstrip("#")) for line in report.splitlines() if line.startswith("#")]
    assert levels[0] == 1 and all(b - a <= 1 for a, b in zip(levels, levels[1:], strict=False)), levels
    page = (out / "report.html").read_text()
    sections = re.findall(r"<h2 id='(s\d+)'>", page)
    assert sections and all(f"<a href='#{s}'>" in page for s in sections)  # the contents link every section
    assert (out / "sweep-tiny" / "boxplots.png").is_file()
    for claim in CLAIMS:
        line = next(text for text in report.splitlines() if text.startswith(f"| {claim}"))
        assert any(v in line for v in ("**reproduced**", "**partly**", "**not reproduced**"))
    for name in ("paper-vc", "paper-ismc", "nominal"):
        for f in ("results.csv", "metrics.json", "checks.json", "path.png", "states.png", "error.png",
                  "inputs.png", "sliding.png"):
            assert (out / name / f).is_file()
    assert (out / "report.html").is_file()


def test_declared_metric_and_check_names_are_what_a_run_produces(tmp_path):
    from carcosim.analysis import CHECK_NAMES, METRIC_NAMES, checks, metrics
    from carcosim.reference import simulate_sampled
    from carcosim.scenarios import BUILTIN

    # every check applies to nominal (an ISMC scenario named nominal); paper-vc has no sliding variable and is
    # not nominal
    expected = {"nominal": CHECK_NAMES,
                "paper-vc": ("fmi_calls_ok", "all_values_finite", "agrees_with_reference")}
    for name, names in expected.items():
        sc = BUILTIN[name].with_settings(stop=2.0)
        cols = simulate_sampled(sc)
        assert tuple(metrics(cols)) == METRIC_NAMES
        assert tuple(c["name"] for c in checks(cols, sc, reference=cols)) == names


@pytest.mark.slow
def test_the_cli_says_its_version_and_run_summarizes_its_checks(built, tmp_path):
    import carcosim

    cli = [sys.executable, "-m", "carcosim.cli"]
    version = subprocess.run(cli + ["--version"], capture_output=True, text=True)
    assert version.returncode == 0 and version.stdout.strip() == f"carcosim {carcosim.__version__}"
    run = subprocess.run(cli + ["run", "paper-ismc", "--ssp", str(built["ssp"]), "--stop", "1", "--quiet", "--out",
                                str(tmp_path / "r")], capture_output=True, text=True)
    assert run.returncode == 0 and "carcosim: checks: all " in run.stdout and " passed" in run.stdout, run.stdout


def test_the_checks_line_names_the_failed_checks(tmp_path):
    from carcosim.cli import _checks_line

    result = [{"name": "a", "pass": True}, {"name": "b", "pass": False}, {"name": "c", "pass": False}]
    assert _checks_line(result, tmp_path / "checks.json").startswith("carcosim: checks: 2 of 3 FAILED (b, c;")


def test_a_reference_folder_can_be_checked(tmp_path):
    cli = [sys.executable, "-m", "carcosim.cli"]
    ref = subprocess.run(cli + ["reference", "paper-vc", "--stop", "1", "--out", str(tmp_path / "ref")],
                         capture_output=True, text=True)
    assert ref.returncode == 0, ref.stderr
    assert json.loads((tmp_path / "ref" / "run.json").read_text())["kind"] == "reference"
    check = subprocess.run(cli + ["check", str(tmp_path / "ref")], capture_output=True, text=True)
    assert check.returncode == 0 and "PASS all_values_finite" in check.stdout, check.stdout + check.stderr
    # a reference is not compared with itself, and it calls no FMU: those checks say they do not apply
    assert "N/A  agrees_with_reference" in check.stdout and "N/A  fmi_calls_ok" in check.stdout


def test_a_reference_into_a_run_folder_leaves_none_of_the_run(built, tmp_path):
    cli = [sys.executable, "-m", "carcosim.cli"]
    out = tmp_path / "folder"
    run = subprocess.run(cli + ["run", "paper-ismc", "--ssp", str(built["ssp"]), "--stop", "1", "--quiet", "--out",
                                str(out)], capture_output=True, text=True)
    assert run.returncode == 0 and (out / "metrics.json").is_file(), run.stderr
    ref = subprocess.run(cli + ["reference", "paper-vc", "--stop", "1", "--out", str(out)], capture_output=True,
                         text=True)
    assert ref.returncode == 0, ref.stderr
    assert {p.name for p in out.iterdir()} == {"results.csv", "run.json"}


@pytest.mark.parametrize("way", ["in process (C)", "spawned (Python)"])
def test_the_background_reference_is_the_in_process_one_and_leaves_no_process(way, monkeypatch):
    import multiprocessing

    from carcosim.cosim import kernel

    if way == "spawned (Python)":  # without the C kernel, the Python reference runs in a spawned process
        monkeypatch.setattr(kernel, "_KERNEL", [None, "disabled by the test"])
    else:
        assert kernel.load() is not None, kernel.unavailable()

    import numpy as np

    from carcosim.errors import CarcosimError
    from carcosim.reference import BackgroundReference, simulate_sampled
    from carcosim.scenarios import BUILTIN, apply_overrides

    sc = BUILTIN["paper-ismc"].with_settings(stop=2.0)
    with BackgroundReference(sc, "jacobi") as ref:
        got = ref.result()
    here = simulate_sampled(sc, coupling="jacobi")
    assert got.keys() == here.keys() and all(np.array_equal(got[k], here[k]) for k in here)
    lost = apply_overrides(BUILTIN["paper-ismc"].with_settings(stop=4.0),
                           [("plant", "on1", False), ("plant", "on2", False), ("plant", "on3", False),
                            ("plant", "a4", 0.5)])
    with BackgroundReference(lost) as ref, pytest.raises(CarcosimError, match="loss of control at t = "):
        ref.result()
    with BackgroundReference(sc) as ref:  # left before its result: killed, not orphaned
        proc = ref.proc
    assert (proc is None) == (way == "in process (C)")
    assert (proc is None or not proc.is_alive()) and not multiprocessing.active_children()


def test_the_reference_file_holds_its_rows_whether_it_completes_or_not(tmp_path):
    """`carcosim reference` writes its rows a block at a time with the master's formatter: the file holds exactly
    the rows the simulation returns (their repr), and a reference that loses control keeps every row it computed,
    up to the sample where it stopped, as results.incomplete.csv."""
    from carcosim.core.errors import LossOfControl
    from carcosim.io.results import repr_lines
    from carcosim.reference import simulate_sampled
    from carcosim.scenarios import BUILTIN, apply_overrides

    sc = BUILTIN["paper-ismc"].with_settings(stop=5.0)  # 5001 rows: two whole blocks and a part
    cols = simulate_sampled(sc, out_dir=tmp_path / "ok")
    body = (tmp_path / "ok" / "results.csv").read_bytes().split(b"\n", 1)[1]
    assert body == repr_lines(zip(*(c.tolist() for c in cols.values()), strict=True))
    lost = apply_overrides(BUILTIN["paper-ismc"], [("plant", "a4", 0.5)])
    with pytest.raises(LossOfControl) as e:
        simulate_sampled(lost, out_dir=tmp_path / "lost")
    assert not (tmp_path / "lost" / "results.csv").exists()
    rows = read_results(tmp_path / "lost" / "results.incomplete.csv")
    assert rows["time"][-1] == e.value.time and len(rows["time"]) == round(e.value.time / lost.step) + 1


@pytest.mark.parametrize("clock", ["sorted", "starting on the window", "one sample back", "a NaN",
                                   "all before the window"])
def test_the_steady_window_holds_the_samples_at_or_after_8_s_in_order(clock):
    # metrics take the window as a slice of a sorted clock (a run's), as the mask t >= 8 otherwise: the same samples
    import importlib

    m = importlib.import_module("carcosim.analysis.metrics")  # the module (the package exports a function so named)
    t = np.arange(0, 20001) * 1e-3
    if clock == "starting on the window":
        t = t + m.STEADY_FROM
    elif clock == "one sample back":
        t[9000] = t[8998]
    elif clock == "a NaN":
        t[12000] = np.nan
    elif clock == "all before the window":
        t = t[:5000]
    w = m._steady(t, np.diff(t))
    expected = t >= m.STEADY_FROM
    if not expected.any():
        assert w is None
        return
    assert np.array_equal(t[w], t[expected], equal_nan=True)
    assert isinstance(w, slice) == (clock in ("sorted", "starting on the window"))


@pytest.mark.parametrize("n", [49, 50, 51, 77, 12001])
def test_chattering_is_its_definition(n):
    """Total variation per second of the signal minus its centred 25-step moving average, SMOOTH_STEPS samples
    left out at each end: against np.convolve(mode="same") written out, to the bit (the metric reads only the
    averages of full windows), and 0 for a signal the average reproduces (a straight line)."""
    import importlib

    m = importlib.import_module("carcosim.analysis.metrics")
    k = m.SMOOTH_STEPS
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    signal = np.cumsum(rng.normal(size=n)) * 1e-2 + np.sign(rng.normal(size=n)) * 1e-3
    got = m.chattering(signal, t)
    if n < 2 * k:
        assert np.isnan(got)
        return
    hf = (signal - np.convolve(signal, np.ones(k) / k, mode="same"))[k:-k]
    duration = t[-k - 1] - t[k]
    expected = float(np.sum(np.abs(np.diff(hf))) / duration) if duration > 0 else float("nan")
    assert got == expected or (np.isnan(got) and np.isnan(expected))
    if n <= 2 * k + 1:  # no difference of two samples to sum
        assert np.isnan(got)
        return
    assert got > 0
    assert m.chattering(2.0 + 0.5 * t, t) < 1e-12  # a ramp: its moving average is itself
    strided = np.stack([signal, -signal], axis=1)[:, 0]  # a column of a rows block
    assert m.chattering(strided, t) == got
