"""The README's snippets for fmpy, libcosim and ecos run as written (after `carcosim build`)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def _snippets():
    section = README.read_text(encoding="utf-8").split("## Using the FMUs elsewhere", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_has_the_three_snippets():
    assert [s.split()[1].rstrip(":") for s in _snippets()] == ["fmpy", "libcosim", "ecos"]


@pytest.mark.slow
@pytest.mark.parametrize("index,module", [(0, "fmpy"), (1, "libcosimpy"), (2, "ecospy")])
def test_each_snippet_runs_as_written(built, tmp_path, index, module):
    pytest.importorskip(module)
    (tmp_path / "build").mkdir()
    for name in ("CarPlant", "IsmcController", "ssp"):
        shutil.copy(built[name], tmp_path / "build" / Path(built[name]).name)
    script = tmp_path / "snippet.py"
    script.write_text(_snippets()[index])
    # TMPDIR: ecos extracts the .ssp into the temporary directory and leaves it there
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "TMPDIR": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr[-3000:]
    numbers = [float(x) for x in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", proc.stdout.split(":", 1)[1])]
    # each tool computes its communication points its own way (fmpy adds up the step, libcosim counts integer
    # nanoseconds), which moves the perturbation's time argument, and so the result, in the last bits; 1e-9 m is
    # far below what a wrong parameter set or coupling changes (Gauss-Seidel against Jacobi: 1e-3 m at 2 s)
    assert numbers == pytest.approx(_expected(index), rel=0, abs=1e-9), proc.stdout
    assert "[debug]" not in proc.stdout + proc.stderr


def _expected(index) -> list:
    """What each snippet prints, computed by carcosim without its FMUs: the plant alone for 1 s of 1 ms steps with
    u = (1, 0.1) (fmpy); the closed loop of paper-ismc at 2 s, Jacobi coupled as libcosim's and ecos's fixed-step
    algorithms are (the reference's Jacobi semantics)."""
    from carcosim.core.plant import CarPlantModel
    from carcosim.reference import simulate_sampled
    from carcosim.scenarios import BUILTIN

    if index == 0:
        plant = CarPlantModel(BUILTIN["paper-ismc"].plant)
        plant.u = (1.0, 0.1)
        for n in range(1000):
            plant.step(n * 1e-3, 1e-3)
        return [plant.q[0], plant.q[1]]
    ref = simulate_sampled(BUILTIN["paper-ismc"].with_settings(stop=2.0), coupling="jacobi")
    return [float(ref["plant.x"][-1]), float(ref["plant.y"][-1])]


def test_the_readme_benchmark_paragraphs_are_those_of_the_recorded_figures():
    """The README's benchmark figures are benchmarks/figures.json rendered (``--record`` writes both, and
    benchmarks/results.md, in one run): none can be edited by hand or left behind by a later recording."""
    import importlib.util
    import json

    root = README.parent
    spec = importlib.util.spec_from_file_location("carcosim_benchmarks", root / "benchmarks" / "run.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    figures = json.loads((root / "benchmarks" / "figures.json").read_text(encoding="utf-8"))
    text = README.read_text(encoding="utf-8")
    block = text[text.index(bench.README_BEGIN):text.index(bench.README_END) + len(bench.README_END)]
    assert block == bench.readme_block(figures)
    assert figures["machine"] in block and figures["date"] in block
    results = (root / "benchmarks" / "results.md").read_text(encoding="utf-8")
    assert (f"Measured {figures['date']} by `python benchmarks/run.py --repeats {figures['repeats']}` on: "
            f"{figures['machine']}.") in results
