"""The paper's figures of a saved run."""

from __future__ import annotations

from pathlib import Path

from ..interrupts import pyplot
from ..io.atomic import save_figure
from ..errors import ResultError
from ..io.bounded import read_json
from ..io.results import COLUMNS, RUN_RECORD_NAME, read_results

DPI = 150  # readable figures; constrained layout: no clipped labels


def compare_runs(path, runs: dict, title: str) -> Path:
    """One figure that overlays runs (``{label: folder}``, e.g. v_c alone and ISMC) on the same axes, with the
    reference: the path, the position error (log scale), u1, u2 and the sliding variables. Written to ``path``."""
    plt = pyplot()  # lazy: start-up time
    import numpy as np

    data = {label: read_results(folder) for label, folder in runs.items()}
    # every series visible: the first run solid and drawn on top, the next ones dashed, lighter and beneath (ISMC's
    # chattering band of u2 would otherwise hide v_c's curve, and two near-equal u1 curves be one)
    looks = [dict(ls="-", lw=1.4, alpha=1.0, zorder=3, color="C0"), dict(ls="--", lw=1.0, alpha=0.55, zorder=2,
                                                                          color="C1"),
             dict(ls="-.", lw=1.0, alpha=0.55, zorder=2, color="C2"), dict(ls=":", lw=1.0, alpha=0.55, zorder=2,
                                                                            color="C3")]
    style = {label: looks[k % len(looks)] for k, label in enumerate(data)}
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), layout="constrained")
    first = next(iter(data.values()))
    ax = axes[0, 0]
    ax.plot(first["controller.x_r"], first["controller.y_r"], "k:", lw=2, label="reference")
    for label, c in data.items():
        ax.plot(c["plant.x"], c["plant.y"], label=label, **style[label])
    ax.set(xlabel="x [m]", ylabel="y [m]", title="path")
    ax.axis("equal")
    ax = axes[0, 1]
    for label, c in data.items():
        e = np.hypot(c["plant.x"] - c["controller.x_r"], c["plant.y"] - c["controller.y_r"])
        ax.semilogy(c["time"], np.maximum(e, 1e-9), label=label, **style[label])
    ax.set(xlabel="t [s]", ylabel="position error [m] (log)", title="position error |(x, y) - (x_r, y_r)|")
    for ax, col, unit in ((axes[1, 0], "u1", "m/s"), (axes[1, 1], "u2", "rad/s")):
        for label, c in data.items():
            ax.plot(c["time"], c[f"controller.{col}"], label=label, **style[label])
        ax.set(xlabel="t [s]", ylabel=f"{col} [{unit}]", title=f"input {col}")
    for ax, col in ((axes[2, 0], "s1"), (axes[2, 1], "s2")):
        for label, c in data.items():
            ax.plot(c["time"], c[f"controller.{col}"], label=label, **style[label])
        ax.set(xlabel="t [s]", ylabel=f"{col} [1/m]", title=f"sliding variable {col} (22)")
    for ax in axes.flat:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    path = Path(path)
    save_figure(fig, path, dpi=DPI)
    plt.close(fig)
    return path


def plot_dir(out_dir, title=None) -> list:
    """The equivalents of the paper's Figs. 5-12 from a saved result, as PNG files in ``out_dir``; for the run of
    a system other than CarIsmc, its components' signals (:func:`plot_system_dir`)."""
    out_dir = Path(out_dir)
    record = _run_record(out_dir)
    if record.get("kind") == "system":
        return plot_system_dir(out_dir, record)
    plt = pyplot()  # lazy: start-up time

    c = read_results(out_dir, required=COLUMNS, min_rows=2)
    name = title or out_dir.name
    t = c["time"]
    files = []

    def save(fig, fname):
        for ax in fig.axes:
            ax.grid(True, alpha=0.3)
        path = out_dir / fname
        save_figure(fig, path, dpi=DPI)
        plt.close(fig)
        files.append(path)

    fig, ax = plt.subplots(figsize=(6.5, 4.5), layout="constrained")
    ax.plot(c["plant.x"], c["plant.y"], "b-", label="robot")
    ax.plot(c["controller.x_r"], c["controller.y_r"], "r:", label="reference")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{name}: x-y path (Figs. 5/8)")
    ax.axis("equal")
    ax.legend()
    save(fig, "path.png")

    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True, layout="constrained")
    for ax, (var, ref, unit) in zip(axes, (("x", "x_r", "m"), ("y", "y_r", "m"), ("theta", "theta_r", "rad"),
                                           ("phi", "phi_r", "rad")), strict=True):
        ax.plot(t, c[f"plant.{var}"], "b-", label=var)
        ax.plot(t, c[f"controller.{ref}"], "r:", label=ref)
        ax.set_ylabel(f"{var} [{unit}]")
        ax.legend(loc="best")
    axes[0].set_title(f"{name}: states and references (Figs. 6/9)")
    axes[-1].set_xlabel("t [s]")
    save(fig, "states.png")

    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.plot(t, c["plant.x"] - c["controller.x_r"], label="e_x")
    ax.plot(t, c["plant.y"] - c["controller.y_r"], label="e_y")
    ax.set(xlabel="t [s]", ylabel="position error [m]", title=f"{name}: position error (Figs. 7/10)")
    ax.legend()
    save(fig, "error.png")

    def two_panels(top, bottom, title, fname):
        """Two stacked signals of the controller: (column, label, unit) each."""
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True, layout="constrained")
        for ax, (col, label, unit), color in zip(axes, (top, bottom), ("tab:blue", "tab:orange"), strict=True):
            ax.plot(t, c[f"controller.{col}"], label=label, color=color)
            ax.set_ylabel(f"{label} [{unit}]")
            ax.legend()
        axes[1].set_xlabel("t [s]")
        axes[0].set_title(f"{name}: {title}")
        save(fig, fname)

    two_panels(("u1", "u1", "m/s"), ("u2", "u2", "rad/s"), "control inputs (Fig. 11)", "inputs.png")
    two_panels(("s1", "s1", "1/m"), ("s2", "s2", "1/m"), "sliding variables (Fig. 12)", "sliding.png")
    return files


def _run_record(out_dir: Path) -> dict:
    """The folder's run.json as a dict ({} without one: a folder of results only)."""
    path = out_dir / RUN_RECORD_NAME
    if not path.is_file():
        return {}
    record = read_json(path, "a run record (run.json)", ResultError)
    return record if isinstance(record, dict) else {}


MAX_PANELS = 12  # signals in one figure of a system's component: more go to further figures, INSTANCE-2.png, ...


def plot_system_dir(out_dir, record: dict) -> list:
    """The figures of a run of any system (run.json's ``"kind": "system"``): for each component, every recorded
    column of it (its outputs, then its inputs) against time, one panel each, labelled with its unit (run.json's
    ``"units"``); as ``INSTANCE.png`` in ``out_dir`` (``INSTANCE-2.png``, ... past :data:`MAX_PANELS` columns).

    Parameters
    ----------
    out_dir : path
        The run's folder.
    record : dict
        Its run.json.

    Returns
    -------
    list of Path
        The figures written.
    """
    plt = pyplot()  # lazy: start-up time

    out_dir = Path(out_dir)
    c = read_results(out_dir, min_rows=2)
    units = record.get("units")
    if not isinstance(units, dict):
        units = {}
    t = c["time"]
    by_instance: dict = {}
    for name in c:
        if name != "time":
            by_instance.setdefault(name.split(".", 1)[0], []).append(name)
    files = []
    for instance, names in by_instance.items():
        for part, first in enumerate(range(0, len(names), MAX_PANELS)):
            chunk = names[first:first + MAX_PANELS]
            cols = 1 if len(chunk) <= 4 else 2
            rows = -(-len(chunk) // cols)
            fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 1.9 * rows + 0.8), sharex=True,
                                     layout="constrained", squeeze=False)
            for ax, name in zip(axes.flat, chunk, strict=False):
                ax.plot(t, c[name], "b-", lw=1.2)
                unit = units.get(name)
                ax.set_ylabel(f"{name.split('.', 1)[1]}" + (f" [{unit}]" if unit else ""))
                ax.grid(True, alpha=0.3)
            for ax in list(axes.flat)[len(chunk):]:
                ax.set_visible(False)
            for ax in axes[-1]:
                ax.set_xlabel("t [s]")
            suffix = f" ({part + 1})" if len(names) > MAX_PANELS else ""
            fig.suptitle(f"{record.get('scenario', out_dir.name)}: {instance}{suffix}")
            path = out_dir / (f"{instance}.png" if part == 0 else f"{instance}-{part + 1}.png")
            save_figure(fig, path, dpi=DPI)
            plt.close(fig)
            files.append(path)
    return files
