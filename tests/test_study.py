"""Beyond the paper: the disturbance channels, the matched-disturbance bound, loss of control, the study and the
report a control engineer reads."""

import html
import json
import math
import subprocess
import sys
from html.parser import HTMLParser

import numpy as np
import pytest

from carcosim.analysis import METRICS, METRIC_UNITS
from carcosim.analysis.study import CHANNELS, error_gain, matched_bound
from carcosim.core import plant
from carcosim.core.params import ActuatorDisturbance, Perturbation
from carcosim.core.planner import time_scaling
from carcosim.cosim import RunSettings, run_scenario
from carcosim.errors import Diverged
from carcosim.scenarios import BUILTIN, apply_overrides

# --- each channel does what docs/equations.md says -----------------------------------------------------------------

Q, U, L, T = (1.0, -2.0, 0.4, 0.3), (1.7, -0.6), 1.3, 2.345
OFF = Perturbation(enabled=True, on1=False, on2=False, on3=False, on4=False)


def _expected(channel, amp):
    x, y, th, ph = Q
    u1, u2 = U
    c, s = math.cos(th), math.sin(th)
    dq = [u1 * c, u1 * s, u1 * math.tan(ph) / L, u2]
    if channel == "P1":
        dq[0] += amp * math.sin(5.0 * T) * s * c
    elif channel == "P2":
        dq[1] += amp * math.cos(5.0 * T) * c * s
    elif channel == "P3":
        dq[2] += amp * math.sin(20.0 * T)
    elif channel == "P4":
        dq[3] += amp * math.sin(10.0 * T)
    elif channel == "delta1":  # g(q) (u + delta): delta1 rides on u1 in the first three rows
        d = amp * math.sin(3.0 * T)
        dq[0], dq[1], dq[2] = (u1 + d) * c, (u1 + d) * s, (u1 + d) * math.tan(ph) / L
    elif channel == "delta2":
        dq[3] += amp * math.sin(2.0 * T)
    return dq


@pytest.mark.parametrize("channel", [c.name for c in CHANNELS])
def test_each_channel_alone_adds_what_the_docs_say(channel):
    ch = next(c for c in CHANNELS if c.name == channel)
    p = ch.plant(0.7)
    got = plant.car_rhs(T, Q, U, L, p.perturbation, act=p.actuator)
    assert np.allclose(got, _expected(channel, 0.7), rtol=1e-14, atol=1e-15)
    off = ch.plant(0.0)
    assert plant.car_rhs(T, Q, U, L, off.perturbation, act=off.actuator) == pytest.approx(_expected(channel, 0.0))


def test_switches_and_a_zero_amplitude_switch_exactly_off():
    base = plant.car_rhs(T, Q, U, L, Perturbation(enabled=False))
    assert plant.car_rhs(T, Q, U, L, OFF, act=ActuatorDisturbance()) == base
    assert plant.car_rhs(T, Q, U, L, Perturbation(enabled=False), act=ActuatorDisturbance(f_u1=9.0, ph_u2=1.0)) == base


def test_the_steering_stop_holds_phi_and_is_off_by_default(fmus, tmp_path):
    """With a real car's stop (0.4 rad) the paper's transient, which steers to 1.5 rad, cannot be flown: the loop
    loses control (a finding, reported); until then |phi| never passes the stop."""
    from carcosim.io.results import read_results

    sc = apply_overrides(BUILTIN["paper-ismc"].with_settings(stop=3.0), [("plant", "phi_max", 0.4)])
    try:
        run_scenario(sc, fmus["ssp"], tmp_path / "stop", RunSettings())
    except Diverged:
        pass
    folder = tmp_path / "stop"
    done = folder / "results.csv"
    cols = read_results(done if done.exists() else folder / "results.incomplete.csv")
    assert len(cols["time"]) > 100 and np.max(np.abs(cols["plant.phi"])) <= 0.4
    free = run_scenario(BUILTIN["paper-ismc"].with_settings(stop=3.0), fmus["ssp"], None, RunSettings()).columns
    assert np.max(np.abs(free["plant.phi"])) > 1.0  # the paper's transient steers far beyond a real car's stop


# --- the matched disturbance: ISMC within the declared bound, v_c alone beyond it --------------------------------

def test_the_error_gain_is_the_l1_norm_of_g():
    """Poles -1, -2, -3 (k = 6, 11, 6): g(t) = -e^-t / 2 + 2 e^-2t - 3 e^-3t / 2 is positive up to t = ln 3 and
    negative after, and its integral G(t) = e^-t / 2 - e^-2t + e^-3t / 2 vanishes at 0 and at infinity, so
    ||g||_1 = 2 G(ln 3) = 4 / 27 by hand."""
    assert error_gain(6.0, 11.0, 6.0) == pytest.approx(4.0 / 27.0, rel=1e-8)
    # the L1 norm bounds the peak of the frequency response (the paper's gains)
    k1, k2, k3 = 26.5, 105.5, 90.0
    w = np.logspace(-3, 3, 2000)
    peak = np.max(np.abs(1j * w / ((1j * w) ** 3 + k1 * (1j * w) ** 2 + k2 * (1j * w) + k3)))
    assert error_gain(k1, k2, k3) >= peak


def test_matched_disturbance_ismc_within_the_declared_bound_and_vc_beyond(built):
    ssp = built["native"]["ssp"]
    sc = BUILTIN["matched-ismc"]
    c = run_scenario(sc, ssp, None, RunSettings()).columns
    b = matched_bound(sc)
    t, p = c["time"], sc.controller
    sd = np.array([time_scaling(x, p.path)[1] for x in t])
    act = sc.plant.actuator
    d2 = act.a_u2 * np.sin(act.f_u2 * t + act.ph_u2)
    with np.errstate(divide="ignore", invalid="ignore"):
        w1 = c["controller.u1"] / sd
        gain = w1 ** 2 / (p.L * np.cos(c["plant.phi"]) ** 2)
        dv1, dv2 = -np.sin(c["plant.theta"]) * gain * d2 / sd, np.cos(c["plant.theta"]) * gain * d2 / sd
    steady = t >= 8.0
    sliding = steady & (sd > 0) & (p.M1 > np.abs(dv1)) & (p.M2 > np.abs(dv2))  # the sliding condition holds
    assert sliding.sum() > 0.8 * steady.sum()
    assert np.max(np.abs(c["controller.s1"][sliding])) <= b["S1"]
    assert np.max(np.abs(c["controller.s2"][sliding])) <= b["S2"]
    e = np.hypot(c["plant.x"] - c["controller.x_r"], c["plant.y"] - c["controller.y_r"])
    assert np.max(e[steady]) <= b["bound_m"]
    v = run_scenario(BUILTIN["matched-vc"], ssp, None, RunSettings()).columns
    ev = np.hypot(v["plant.x"] - v["controller.x_r"], v["plant.y"] - v["controller.y_r"])
    assert np.max(ev[steady]) > b["bound_m"]


# --- loss of control: stopped with a message, never an overflow --------------------------------------------------

UNSTABLE = [("plant", "on1", False), ("plant", "on2", False), ("plant", "on3", False), ("plant", "a4", 0.5)]


@pytest.mark.parametrize("engine", ["c", "python"])
@pytest.mark.parametrize("coupling", ["gauss-seidel", "jacobi"])
def test_a_loop_that_loses_control_stops_with_the_quantity_time_and_value(fmus, tmp_path, engine, coupling):
    sc = apply_overrides(BUILTIN["paper-ismc"].with_settings(stop=4.0), UNSTABLE)
    out = tmp_path / "run"
    with pytest.raises(Diverged) as e:
        run_scenario(sc, fmus["ssp"], out, RunSettings(coupling=coupling, engine=engine))
    assert "|phi|" in e.value.reason and "max_steering" in e.value.reason and 1.0 < e.value.time < 3.0
    assert "lost control at t = " in str(e.value)
    assert not (out / "results.csv").exists() and (out / "results.incomplete.csv").is_file()
    rows = np.loadtxt(out / "results.incomplete.csv", delimiter=",", skiprows=1)
    assert np.all(np.isfinite(rows)) and np.max(np.abs(rows[:, 1:3])) < 100.0  # nothing overflowed
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["diverged_at_s"] == e.value.time
    record = json.loads((out / "run.json").read_text())
    assert record["status"] == "failed" and record["failure"]["diverged_at_s"] == e.value.time


@pytest.mark.parametrize("engine", ["c", "python"])
def test_the_reference_stops_on_the_same_loss_of_control(fmus, engine):
    """The same loss of control: the reference (either engine) stops at the co-simulation's sample, on the same
    quantity with the same value and bound (the same computation: the reason's text, whose numbers are reprs)."""
    from carcosim.core.errors import LossOfControl
    from carcosim.reference import simulate_sampled

    sc = apply_overrides(BUILTIN["paper-ismc"].with_settings(stop=4.0), UNSTABLE)
    with pytest.raises(Diverged) as cosim:
        run_scenario(sc, fmus["ssp"], None, RunSettings())
    with pytest.raises(LossOfControl) as ref:
        simulate_sampled(sc, engine=engine)
    assert (ref.value.time, ref.value.reason) == (cosim.value.time, cosim.value.reason)
    assert "|phi|" in ref.value.reason and "max_steering" in ref.value.reason


def test_the_cli_says_the_loop_lost_control(built, tmp_path):
    cmd = [sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp", str(built["native"]["ssp"]),
           "--stop", "4", "--quiet", "--out", str(tmp_path / "r")] + [f"--set={i}.{p}={v}" for i, p, v in UNSTABLE]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 1 and "lost control at t = " in proc.stderr and "Traceback" not in proc.stderr


# --- the study and the report -------------------------------------------------------------------------------------

class _Doc(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.text, self.stack = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag not in ("img", "meta", "br"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        assert self.stack and self.stack[-1] == tag, (tag, self.stack[-3:])
        self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


@pytest.mark.slow
@pytest.mark.xdist_group("demo")  # one demo per test run (conftest.demo_run)
def test_demo_report_is_html_with_tables_figures_checks_and_units(demo_run):
    out, proc = demo_run
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    page = (out / "report.html").read_text()
    doc = _Doc()
    doc.feed(page)
    doc.close()
    assert not doc.stack  # every element closed
    assert "<pre>" not in page and "![" not in page and "](" not in page and "|---|" not in page
    assert "**" not in page and "`" not in page  # bold and code rendered, not left as markdown
    assert {"table", "img", "h2", "figure"} <= set(doc.tags)
    text = " ".join(doc.text)
    for name, unit, _ in METRICS:  # every metric in a row with its unit, from the one table
        assert f"<td><code>{name}</code></td><td>{html.escape(unit)}</td>" in page, name
    for name in ("agrees_with_reference", "all_values_finite"):
        assert name in text
    assert "Which disturbances ISMC rejects" in text and "prediction" in text
    for f in ("compare-paper.png", "compare-matched.png", "study/channels.png", "study/boundary_layer.png"):
        assert (out / f).is_file() and f in page
    m = json.loads((out / "matched-ismc" / "metrics.json").read_text())
    assert m["units"] == {k: METRIC_UNITS[k] for k in m if k != "units"}
    study = json.loads((out / "study" / "study.json").read_text())
    assert len(study["grid"]) == 2 * 6 * len(CHANNELS) and all(len(p) == 4 for p in study["predictions"])


@pytest.mark.slow
def test_a_sweep_summary_pairs_the_modes_and_qualifies_small_n(built, tmp_path):
    from carcosim.sweep import load_spec, run_sweep

    spec_path = tmp_path / "pair.toml"
    spec_path.write_text('name = "pair"\nbase = "paper-ismc"\nsamples = 4\nseed = 3\nstop = 9.0\n'
                         '[vary]\n"plant.ph1" = { uniform = [0.0, 6.283185307179586] }\n'
                         '[modes.vc]\n"controller.ismc" = false\n[modes.ismc]\n"controller.ismc" = true\n')
    res = run_sweep(load_spec(spec_path), built["native"]["ssp"], tmp_path / "out", progress=False)
    (pair,) = res.summary["paired"]
    assert pair["mode"] == "ismc" and pair["against"] == "vc" and pair["n"] == 4
    assert 0.0 <= pair["ci"][0] <= pair["fraction"] <= pair["ci"][1] <= 1.0
    text = (tmp_path / "out" / "summary.md").read_text()
    assert "Paired comparison" in text and f"{pair['better']} of 4" in text
    assert "n = 4" in text and "mean little" in text  # below the minimum n, the caveat


def test_the_clis_list_of_scenarios_is_the_librarys():
    from carcosim.cli import BUILTIN_NAMES

    assert tuple(BUILTIN) == BUILTIN_NAMES
