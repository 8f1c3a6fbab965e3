"""Metrics, checks, plots and the reproduction report (placeholder filled in below)."""


def evaluate_run(out_dir, scenario, coupling="gauss-seidel", fmi_calls_ok=True) -> bool:
    return True
