"""Every figure reads at a glance: rendered here (the demo's own data) and checked for what can be checked —
every text inside the canvas, no two texts on top of each other, a unit on every axis that has a label."""

import json

import pytest

from carcosim.io import atomic


def _texts(fig):
    """The figure's visible texts with their boxes in display units: (what, text, bbox)."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    out = []
    if fig._suptitle is not None and fig._suptitle.get_text():
        out.append(("suptitle", fig._suptitle.get_text(), fig._suptitle.get_window_extent(renderer)))
    for ax in fig.axes:
        for what, t in (("title", ax.title), ("title", ax._left_title), ("title", ax._right_title),
                        ("xlabel", ax.xaxis.label), ("ylabel", ax.yaxis.label)):
            if t.get_text() and t.get_visible():
                out.append((what, t.get_text(), t.get_window_extent(renderer)))
        for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            lo, hi = sorted(limits)
            span = (hi - lo) * 1e-9
            for tick in axis.get_major_ticks():  # only those drawn: inside the view limits
                label = tick.label1
                if label.get_text() and label.get_visible() and lo - span <= tick.get_loc() <= hi + span:
                    out.append(("tick", label.get_text(), label.get_window_extent(renderer)))
        for t in ax.texts:
            if t.get_text() and t.get_visible():
                out.append(("annotation", t.get_text(), t.get_window_extent(renderer)))
        legend = ax.get_legend()
        if legend is not None and legend.get_visible():
            out.append(("legend", "legend", legend.get_window_extent(renderer)))
    return out


def figure_problems(fig, name) -> list:
    bounds = fig.bbox
    texts = _texts(fig)
    problems = []
    for what, text, box in texts:
        if box.x0 < bounds.x0 - 1 or box.y0 < bounds.y0 - 1 or box.x1 > bounds.x1 + 1 or box.y1 > bounds.y1 + 1:
            problems.append(f"{name}: {what} {text!r} is clipped by the canvas")
    for ax in fig.axes:
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if label and not ("[" in label and "]" in label):
                problems.append(f"{name}: axis label {label!r} has no unit")
    for i, (w1, t1, b1) in enumerate(texts):
        for w2, t2, b2 in texts[i + 1:]:
            if b1.overlaps(b2) and not ({w1, w2} == {"tick"} and t1 == t2):
                inter = (min(b1.x1, b2.x1) - max(b1.x0, b2.x0)) * (min(b1.y1, b2.y1) - max(b1.y0, b2.y0))
                if inter > 4.0:  # more than a couple of pixels: one covers the other
                    problems.append(f"{name}: {w1} {t1!r} overlaps {w2} {t2!r}")
    return problems


@pytest.fixture
def captured(monkeypatch):
    """Every figure the library saves, kept open for the checks: ``[(file name, figure)]``."""
    import matplotlib.pyplot as plt

    figures = []

    def keep(fig, path, **kw):
        figures.append((path.name if hasattr(path, "name") else str(path), fig))
        fig.savefig(path, **kw)

    from carcosim.analysis import plots, study
    from carcosim.sweep import summary

    for module in (plots, study, summary, atomic):
        monkeypatch.setattr(module, "save_figure", keep)
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda *a, **k: None)  # kept for the checks, closed below
    yield figures
    for _name, fig in figures:
        close(fig)


@pytest.mark.slow
@pytest.mark.xdist_group("demo")  # one demo per test run (conftest.demo_run)
def test_every_figure_reads_at_a_glance(demo_run, captured, tmp_path, built):
    from carcosim.analysis import compare_runs, endpoints, plot_dir
    from carcosim.analysis.study import CHANNELS
    from carcosim.analysis.study import _plots as study_plots
    from carcosim.scenarios import BUILTIN
    from carcosim.ssp import read_system
    from carcosim.sweep import load_spec
    from carcosim.sweep.summary import summarize

    out, proc = demo_run
    assert proc.returncode == 0, proc.stderr
    plot_dir(out / "paper-ismc", title="paper-ismc")
    for what in ("paper", "matched"):
        compare_runs(tmp_path / f"compare-{what}.png", {"v_c alone": out / f"{what}-vc", "ISMC": out / f"{what}-ismc"},
                     f"{what}: v_c alone against ISMC, with the reference")
    data = json.loads((out / "study" / "study.json").read_text())
    study_plots(tmp_path, data["grid"], data["widths"], data["bound"], data["width"], data["knees"])
    case, amp = endpoints.ENDS_CASE
    channel = next(c for c in CHANNELS if c.name == case)
    system = read_system(built["native"]["ssp"])
    try:
        label = f"{case} at {amp:g} {channel.unit}"
        _rows, traces = endpoints.ends_table(system, [(label, channel.plant(amp))])
    finally:
        system.close()
    endpoints.plots(tmp_path, data["held"], traces, label, amp, BUILTIN["nominal"].controller, CHANNELS,
                    data["authority_radps"])
    sweep = out / "sweep-tiny"
    summarize(sweep, load_spec(json_spec(sweep, tmp_path)))
    names = [n for n, _ in captured]
    assert {"compare-paper.png", "channels.png", "boundary_layer.png", "held.png", "ends.png", "boxplots.png",
            "scatter.png"} <= set(names)
    problems = [p for name, fig in captured for p in figure_problems(fig, name)]
    assert problems == [], "\n".join(problems)


def json_spec(sweep_folder, tmp_path):
    """The sweep's spec back as a file, from the record the sweep keeps (sweep.json)."""
    import tomllib  # noqa: F401  (the record holds the parsed TOML)

    record = json.loads((sweep_folder / "sweep.json").read_text())
    spec = tmp_path / "spec.toml"
    lines = [f'name = "{record["spec"]["name"]}"', f'stop = {record["spec"]["stop"]}', "[vary]"]
    for k, v in record["spec"]["vary"].items():
        (kind, args), = v.items()
        lines.append(f'"{k}" = {{ {kind} = {args!r} }}')
    for mode, table in record["spec"]["modes"].items():
        lines.append(f"[modes.{mode}]")
        lines += [f'"{k}" = {str(v).lower()}' for k, v in table.items()]
    spec.write_text("\n".join(lines) + "\n")
    return spec
