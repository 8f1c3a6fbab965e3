"""The remedies of the endpoints issue (``controller.remedy``): what each does to the law, derived here by hand, the
same bits in every kind of FMU, the parameter refused out of its domain, and the study's own tools (the search,
the sliding margin, the knee) on cases whose answer is known without the code under test."""

import json
import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from carcosim.analysis import metrics
from carcosim.analysis.endpoints import _search, sliding_margin
from carcosim.analysis.study import CHANNELS, knee
from carcosim.core import control, planner
from carcosim.core.errors import InvalidParameter
from carcosim.core.params import ControllerParams
from carcosim.cosim import RunSettings, run_scenario
from carcosim.errors import Diverged
from carcosim.scenarios import BUILTIN, Scenario

PATH = ControllerParams().path
DX, T = PATH.x_final - PATH.x_start, PATH.tf - PATH.t0


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "carcosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


# --- the law --------------------------------------------------------------------------------------------------------

def test_the_gain_schedule_keeps_the_authority_in_time_and_is_bounded():
    c = ControllerParams(remedy=1, gain_cap=100.0)
    ref = 1.875 * DX / T  # the quintic's peak speed, 30 tau^2 (1 - tau)^2 at tau = 1/2, by hand
    assert planner.peak_sigma_dot(PATH) == ref
    assert planner.time_scaling(PATH.t0 + T / 2, PATH)[1] == pytest.approx(ref, rel=1e-15)
    for sd in (ref, 1.0, 0.3, 0.05, ref / 100.0):
        assert control.gain_schedule(sd, c) * sd == pytest.approx(ref, rel=1e-15)  # M rho |sigma_dot| = M ref
        assert control.gain_schedule(-sd, c) == control.gain_schedule(sd, c)
    for sd in (0.0, 1e-9, ref / 1000.0):
        assert control.gain_schedule(sd, c) == pytest.approx(100.0, rel=1e-15)  # the cap
    assert control.gain_schedule(2 * ref, c) == pytest.approx(0.5)


def test_the_blended_timing_law_is_bounded_away_from_rest_on_the_same_path():
    beta = 0.5
    ts = np.linspace(PATH.t0, PATH.tf, 4001)
    law = np.array([planner.blended_time_scaling(t, PATH, beta) for t in ts])
    assert law[0, 0] == PATH.x_start and law[-1, 0] == pytest.approx(PATH.x_final, abs=1e-12)
    assert np.all(law[:, 1] >= beta * DX / T * (1 - 1e-15))  # bounded away from zero, the ends included
    assert law[0, 1] == law[-1, 1] == beta * DX / T
    assert np.max(law[:, 1]) == pytest.approx(((1 - beta) * 1.875 + beta) * DX / T, rel=1e-6)
    peak = planner.peak_sigma_dot(PATH, beta)  # the bound E5 uses: the law's own speed at its middle
    assert peak == pytest.approx(planner.blended_time_scaling(PATH.t0 + T / 2, PATH, beta)[1], rel=1e-15)
    assert peak >= np.max(law[:, 1]) * (1 - 1e-15)
    # its derivatives are those of sigma (central differences)
    h = ts[1] - ts[0]
    assert np.allclose((law[2:, 0] - law[:-2, 0]) / (2 * h), law[1:-1, 1], atol=1e-6)
    assert np.allclose((law[2:, 1] - law[:-2, 1]) / (2 * h), law[1:-1, 2], atol=1e-6)
    # at rest before and after
    assert planner.blended_time_scaling(PATH.t0 - 1, PATH, beta) == (PATH.x_start, 0.0, 0.0)
    assert planner.blended_time_scaling(PATH.tf + 1, PATH, beta) == (PATH.x_final, 0.0, 0.0)
    # beta = 1: constant speed
    assert all(planner.blended_time_scaling(t, PATH, 1.0)[1] == DX / T for t in ts)


@pytest.mark.parametrize("remedy", [0, 1, 2, 3])
def test_each_remedy_changes_the_law_as_declared(remedy):
    """The switching term of each remedy, derived by hand from (27) and the remedy's definition."""
    params = ControllerParams(remedy=remedy, gain_cap=50.0, timing_blend=0.25)
    paper = ControllerParams()
    q, w1, dw1, Z = (2.0, 2.1, 0.2, 0.05), 1.1, 0.3, (0.01, -0.02)
    for t in (0.0, 0.01, 0.5, 10.0, 19.99, 20.0):
        ev = control.evaluate_control(t, q, w1, dw1, Z, params)
        tau = (t - PATH.t0) / T
        if remedy & 2:
            speed = DX * (0.75 * 30 * tau ** 2 * (1 - tau) ** 2 + 0.25) / T
        else:
            speed = DX * 30 * tau ** 2 * (1 - tau) ** 2 / T
        assert ev.sigma_dot == pytest.approx(speed, rel=1e-12, abs=1e-15)
        rho = min(1.875 * DX / T / abs(speed), 50.0) if (remedy & 1) and speed != 0 else (50.0 if remedy & 1 else 1)
        v_disc = (ev.v[0] - ev.vc[0], ev.v[1] - ev.vc[1])
        assert v_disc == pytest.approx((-paper.M1 * rho * np.sign(ev.s[0]), -paper.M2 * rho * np.sign(ev.s[1])),
                                       rel=1e-12)
        assert ev.u1 == w1 * ev.sigma_dot
    if remedy == 0:  # the paper's law, bit for bit
        for t in (0.0, 0.5, 10.0):
            a = control.evaluate_control(t, q, w1, dw1, Z, params)
            b = control.evaluate_control(t, q, w1, dw1, Z, paper)
            assert (a.u1, a.u2, a.v, a.s, a.dZ) == (b.u1, b.u2, b.v, b.s, b.dZ)


@pytest.mark.parametrize("kw,culprit", [
    (dict(remedy=4), "controller.remedy"), (dict(remedy=-1), "controller.remedy"),
    (dict(remedy=1.0), "controller.remedy"), (dict(remedy=True), "controller.remedy"),
    (dict(gain_cap=0.5), "controller.gain_cap"), (dict(gain_cap=math.nan), "controller.gain_cap"),
    (dict(timing_blend=0.0), "controller.timing_blend"), (dict(timing_blend=1.5), "controller.timing_blend"),
])
def test_a_remedy_out_of_its_domain_is_refused_naming_it(kw, culprit):
    with pytest.raises(InvalidParameter) as e:
        ControllerParams(**kw)
    assert e.value.name == culprit


# --- the FMUs ------------------------------------------------------------------------------------------------------

def _kinds(built):
    return {"pythonfmu FMI 2.0": built["ssp"], "native FMI 2.0": built["native"]["ssp"],
            "pythonfmu FMI 3.0": built["fmi3"]["ssp"], "native FMI 3.0": built["native"]["fmi3"]["ssp"]}


@pytest.mark.slow
@pytest.mark.parametrize("remedy", [1, 2, 3])
def test_every_kind_of_fmu_gives_a_remedys_bits(built, tmp_path, remedy):
    """matched-ismc under each remedy: the same results.csv bytes through all four kinds of FMU, and other bytes
    than the paper's law's (the remedy is applied, not ignored)."""
    sc = BUILTIN["matched-ismc"]
    sc = replace(sc, controller=replace(sc.controller, remedy=remedy))
    got = {}
    for kind, ssp in _kinds(built).items():
        res = run_scenario(sc, ssp, tmp_path / kind.replace(" ", "_"), RunSettings())
        got[kind] = res.results_path.read_bytes()
    assert len(set(got.values())) == 1, [k for k in got if got[k] != got["native FMI 2.0"]]
    paper = run_scenario(BUILTIN["matched-ismc"], built["native"]["ssp"], tmp_path / "paper", RunSettings())
    assert paper.results_path.read_bytes() != got["native FMI 2.0"]


def test_the_remedy_is_what_holds_a_disturbance_the_paper_law_loses(built):
    """delta2 at 10 rad/s: the paper's law loses control near t0 (where sigma_dot vanishes), remedy 1 holds it
    through the whole run, with the steering angle away from its bound."""
    d2 = next(c for c in CHANNELS if c.name == "delta2")
    plant = d2.plant(10.0)
    with pytest.raises(Diverged) as e:
        run_scenario(Scenario("paper", plant, BUILTIN["nominal"].controller), built["native"]["ssp"])
    assert e.value.time < 0.1 * T and "phi" in e.value.reason
    res = run_scenario(Scenario("remedy", plant, replace(BUILTIN["nominal"].controller, remedy=1)),
                       built["native"]["ssp"])
    assert res.steps == BUILTIN["nominal"].n_steps
    assert np.max(np.abs(res.columns["plant.phi"])) < 0.5


def test_the_cli_sets_the_remedy_and_refuses_one_out_of_its_domain(built, tmp_path):
    out = tmp_path / "r1"
    done = _cli("run", "matched-ismc", "--ssp", built["native"]["ssp"], "--set", "controller.remedy=1", "--out", out,
                "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    lib = run_scenario(replace(BUILTIN["matched-ismc"], controller=replace(BUILTIN["matched-ismc"].controller,
                                                                            remedy=1)),
                       built["native"]["ssp"], tmp_path / "lib", RunSettings())
    assert (out / "results.csv").read_bytes() == lib.results_path.read_bytes()
    assert json.loads((out / "run.json").read_text())["parameters"]["controller"]["remedy"] == 1
    for value, what in (("4", "remedy"), ("1.5", "remedy"), ("x", "remedy")):
        bad = tmp_path / f"bad{value}"
        done = _cli("run", "matched-ismc", "--ssp", built["native"]["ssp"], "--set", f"controller.{what}={value}",
                    "--out", bad, "--quiet", cwd=tmp_path)
        assert done.returncode == 2, (value, done.stderr)
        assert "controller.remedy" in done.stderr and "Traceback" not in done.stderr, done.stderr
        assert not bad.exists()


# --- the study's tools, on cases whose answer is known -----------------------------------------------------------

def test_the_search_brackets_and_bisects_a_known_threshold():
    threshold = 7.3  # held below, lost above (in units of the channel's reference)
    calls = []

    def run_at(f):
        calls.append(f)
        return {"status": "ok" if f <= threshold else "diverged", "diverged_at_s": 1.0, "reason": "x"}

    found = _search(run_at, {}, 0.1)
    assert found["held_factor"] <= threshold < found["lost_factor"]
    assert found["lost_factor"] / found["held_factor"] == pytest.approx(3 ** (1 / 32), rel=0.02)
    assert len(calls) == len(set(calls))  # no amplitude run twice
    down = _search(run_at, {}, 30.0)  # a start above the threshold searches down
    assert down["held_factor"] <= threshold < down["lost_factor"]
    capped = _search(lambda f: {"status": "ok"}, {}, 0.1)
    assert capped["lost_factor"] is None and capped["held_factor"] == 3000.0
    never = _search(lambda f: {"status": "failed", "reason": "no"}, {}, 1.0)
    assert never["held_factor"] == 0.0


def test_the_sliding_margin_recovers_a_known_disturbance():
    """s built step by step as ds = dsigma (v_disc + d) with a known d: the margin is M rho - |d| exactly (to
    rounding), for the paper's law and for the gain schedule."""
    for remedy in (0, 1):
        params = ControllerParams(remedy=remedy)
        t = np.arange(0, 20001) * 1e-3
        sc = np.array([control.controller_time_scaling(x, params) for x in t])
        s1, s2 = [0.0], [0.0]
        d1, d2 = 3.0, -7.0
        for n in range(len(t) - 1):
            rho = control.gain_schedule(sc[n, 1], params) if remedy else 1.0
            ds = sc[n + 1, 0] - sc[n, 0]
            s1.append(s1[-1] + ds * (-params.M1 * rho * np.sign(s1[-1]) + d1))
            s2.append(s2[-1] + ds * (-params.M2 * rho * np.sign(s2[-1]) + d2))
        cols = {"time": t, "controller.s1": np.array(s1), "controller.s2": np.array(s2)}
        m = sliding_margin(cols, params, 5.0, 15.0)
        rho = np.array([control.gain_schedule(v, params) for v in m["sigma_dot"]]) if remedy else 1.0
        assert np.allclose(m["margin1"], params.M1 * rho - abs(d1), rtol=1e-6, atol=1e-6)
        assert np.allclose(m["margin2"], params.M2 * rho - abs(d2), rtol=1e-6, atol=1e-6)
        assert m["time"][0] == 5.0 and m["time"][-1] < 15.0


def test_the_knee_is_the_corner_of_an_l_shaped_curve():
    # chattering falls by decades at no cost until b = 0.1, then the error grows: the corner is b = 0.1
    pts = [(0.0, 1e4, 1.0), (0.01, 1e3, 1.0), (0.1, 1e-2, 1.02), (1.0, 1e-3, 3.0)]
    assert knee(pts) == 0.1
    # a straight trade-off has its ends on the chord: the narrower end wins the tie
    line = [(b, 10 ** (4 - k), 10 ** (k / 3)) for k, b in enumerate((0.0, 0.1, 1.0, 10.0))]
    assert knee(line) == 0.0
    assert knee(pts[:2]) is None


def test_a_scenario_file_and_a_sweep_set_the_remedy(built, tmp_path):
    """remedy like any other parameter: in a scenario file's [set], and as a sweep's mode (each row the run of its
    values, with the agreement check against the reference computed with the same remedy passing)."""
    import csv

    ssp = built["native"]["ssp"]
    (tmp_path / "r.toml").write_text('base = "matched-ismc"\nstop = 2.0\n[set]\n"controller.remedy" = 3\n')
    done = _cli("run", "r.toml", "--ssp", ssp, "--out", "file", "--quiet", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    sc = BUILTIN["matched-ismc"]
    lib = run_scenario(replace(sc, controller=replace(sc.controller, remedy=3)), ssp, tmp_path / "lib",
                       RunSettings(stop=2.0))
    assert (tmp_path / "file" / "results.csv").read_bytes() == lib.results_path.read_bytes()
    (tmp_path / "spec.toml").write_text(
        'name = "rem"\nbase = "matched-ismc"\nsamples = 2\nseed = 1\nstop = 2.0\n[vary]\n'
        '"plant.a_u2" = { uniform = [0.5, 1.0] }\n[modes.paper]\n"controller.remedy" = 0\n'
        '[modes.r1]\n"controller.remedy" = 1\n')
    done = _cli("sweep", "spec.toml", "--ssp", ssp, "--out", "sweep", "--quiet", "--workers", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    rows = list(csv.DictReader((tmp_path / "sweep" / "runs.csv").open()))
    assert len(rows) == 4 and all(r["checks_pass"] == "true" and r["check_agrees_with_reference"] == "pass"
                                  for r in rows), rows
    for r in rows:
        a = float(r["plant.a_u2"])
        c = replace(sc.controller, remedy=1 if r["mode"] == "r1" else 0)
        res = run_scenario(replace(sc, plant=replace(sc.plant, actuator=replace(sc.plant.actuator, a_u2=a)),
                                   controller=c), ssp, None, RunSettings(stop=2.0))
        assert float(r["rms_position_error_m"]) == metrics(res.columns)["rms_position_error_m"], r["mode"]
