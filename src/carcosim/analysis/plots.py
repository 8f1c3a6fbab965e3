"""The paper's figures of a saved run."""

from __future__ import annotations

from pathlib import Path

from ..io.results import read_results


def plot_dir(out_dir, title=None) -> list:
    """The equivalents of the paper's Figs. 5-12 from a saved result, as PNG files in ``out_dir``."""
    import matplotlib  # lazy: start-up time

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: start-up time

    out_dir = Path(out_dir)
    c = read_results(out_dir)
    name = title or out_dir.name
    t = c["time"]
    files = []

    def save(fig, fname):
        fig.tight_layout()
        path = out_dir / fname
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.plot(c["plant.x"], c["plant.y"], "b-", label="robot")
    ax.plot(c["controller.x_r"], c["controller.y_r"], "r:", label="reference")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{name}: x-y path (Figs. 5/8)")
    ax.axis("equal")
    ax.legend()
    save(fig, "path.png")

    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    for ax, (var, ref, unit) in zip(axes, (("x", "x_r", "m"), ("y", "y_r", "m"), ("theta", "theta_r", "rad"),
                                           ("phi", "phi_r", "rad")), strict=True):
        ax.plot(t, c[f"plant.{var}"], "b-", label=var)
        ax.plot(t, c[f"controller.{ref}"], "r:", label=ref)
        ax.set_ylabel(f"{var} [{unit}]")
        ax.legend(loc="best")
    axes[0].set_title(f"{name}: states and references (Figs. 6/9)")
    axes[-1].set_xlabel("t [s]")
    save(fig, "states.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(t, c["plant.x"] - c["controller.x_r"], label="e_x")
    ax.plot(t, c["plant.y"] - c["controller.y_r"], label="e_y")
    ax.set(xlabel="t [s]", ylabel="position error [m]", title=f"{name}: position error (Figs. 7/10)")
    ax.legend()
    save(fig, "error.png")

    def two_panels(top, bottom, title, fname):
        """Two stacked signals of the controller: (column, label, unit) each."""
        fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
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
