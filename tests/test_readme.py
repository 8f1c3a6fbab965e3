"""The README's snippets for fmpy, libcosim and ecos run as written (after `carcosim build`)."""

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
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    numbers = [float(x) for x in re.findall(r"-?\d+\.\d+(?:e-?\d+)?", proc.stdout.split(":", 1)[1])]
    assert len(numbers) == 2 and all(abs(v) < 100 for v in numbers), proc.stdout
    assert "[debug]" not in proc.stdout + proc.stderr
