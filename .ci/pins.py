#!/usr/bin/env python3
"""The versions CI runs with, and the way to try newer ones on purpose (standard library only).

CI (.ci/run) installs the project from its own files in a fresh virtual environment per configuration, under a
lock: pip's PIP_CONSTRAINT and PIP_BUILD_CONSTRAINT name .ci/constraints/<configuration>.txt, so the README's
commands run exactly as written and resolve to the same version of everything, including what the project's ranges
leave open and what pip installs to build it. The tools that judge the code (linters, type checker, test runner and
plugins) are pinned exactly in pyproject.toml's test extra, the one place for them; the runtime dependencies keep
their ranges there, and CI proves both ends:

  upper-py3.X    what `pip install -e ".[all]"` resolved to on Python 3.X when the locks were last made
  lowest-py3.X   every runtime dependency at the floor pyproject.toml gives it (`name>=V` installed as `name==V`),
                 the rest as pip resolved it then

Commands (run from anywhere; they read the checkout this file is in):
  python3 .ci/pins.py pythons           the Pythons the classifiers claim, and which interpreter stands for each
  python3 .ci/pins.py find 3.12         the path of a Python 3.12 on this machine (exit status 1 if it has none)
  python3 .ci/pins.py lock [CONFIG...]  make the locks again from fresh installs: an upgrade is this, then a review of
                                        the diff, then CI (all configurations when none is named)
  python3 .ci/pins.py newest [3.X...]   the newest release of everything (every pin and range lifted) in a fresh
                                        venv per Python: runs ruff, mypy and the fast tests, and reports which versions
                                        moved from the lock and what failed. It decides nothing (CI does not run it);
                                        its exit status is 1 when something failed
"""

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONSTRAINTS = ROOT / ".ci" / "constraints"
# the configurations CI runs, in its order: (name, Python, tier); the first one also runs the demo, the linters
# and the validation, and the full suite; the others run the fast tier (the CI budget: tests/test_packaging.py)
MATRIX = (("upper-py3.11", "3.11", "full"), ("lowest-py3.12", "3.12", "fast"), ("upper-py3.13", "3.13", "fast"))
TIERS = {"full": "", "fast": ' -m "not slow"'}
_REQUIREMENT = re.compile(r"^\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(\[[^\]]*\])?\s*(.*)$")


def project() -> dict:
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]


def claimed_pythons() -> list[str]:
    """The minor versions pyproject.toml's classifiers name, in order."""
    versions = [c.rsplit("::", 1)[1].strip() for c in project()["classifiers"]
                if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)]
    return sorted(versions, key=lambda v: tuple(map(int, v.split("."))))


def normalize(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def requirement(spec: str) -> tuple[str, str, str]:
    """``(name, extras, version specifier)`` of a requirement string (this project's have no markers)."""
    m = _REQUIREMENT.match(spec)
    if m is None or ";" in spec:
        raise SystemExit(f"pins: cannot read the requirement {spec!r} in pyproject.toml")
    return m.group(1), m.group(2) or "", m.group(3).strip()


def runtime_requirements() -> list[str]:
    """What the library needs to run and what its users install beside it: the dependencies and every extra but
    the test tools (the project's own self-references, carcosim[...], left out)."""
    p = project()
    specs = list(p["dependencies"])
    for extra, items in p["optional-dependencies"].items():
        if extra != "test":
            specs += [s for s in items if normalize(requirement(s)[0]) != "carcosim"]
    return specs


def floors() -> list[str]:
    """Every runtime requirement at its lowest admitted version, as pins."""
    pins = []
    for spec in runtime_requirements():
        name, _, version = requirement(spec)
        m = re.fullmatch(r"(?:>=|==)\s*([0-9][0-9A-Za-z.]*)", version)
        if m is None:
            raise SystemExit(f"pins: {spec!r} in pyproject.toml has no single lower bound (>=V or ==V) for CI to prove")
        pins.append(f"{name}=={m.group(1)}")
    return pins


def _base(python: str, minor: str) -> str | None:
    """The base interpreter behind ``python`` (itself, or the one a virtual environment was made from) if it is
    Python ``minor`` and can make a venv; else None. CI's environments are made from a base interpreter, never from
    another environment's."""
    code = ("import sys, venv, ensurepip; print('%d.%d' % sys.version_info[:2]); "
            "print(getattr(sys, '_base_executable', sys.executable))")
    try:
        out = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    lines = out.stdout.split("\n")
    if out.returncode != 0 or len(lines) < 2 or lines[0].strip() != minor:
        return None
    base = lines[1].strip()
    return base if base and os.access(base, os.X_OK) else python


def find_python(minor: str) -> str | None:
    """An interpreter of Python ``minor`` that can make a venv: ``python<minor>`` on PATH, then pyenv's
    installations (the newest patch release first), then the usual system places."""
    candidates = [shutil.which(f"python{minor}")]
    pyenv = Path(os.environ.get("PYENV_ROOT", Path.home() / ".pyenv")) / "versions"
    if pyenv.is_dir():
        patches = [p for p in pyenv.iterdir() if re.fullmatch(re.escape(minor) + r"\.\d+", p.name)]
        patches.sort(key=lambda p: int(p.name.rsplit(".", 1)[1]), reverse=True)
        candidates += [str(p / "bin" / f"python{minor}") for p in patches]
    candidates += [f"/usr/bin/python{minor}", f"/usr/local/bin/python{minor}"]
    for c in candidates:
        base = _base(c, minor) if c and os.access(c, os.X_OK) else None
        if base:
            return base
    return None


def _run(cmd, env=None, **kw) -> subprocess.CompletedProcess:
    print("  $", " ".join(map(str, cmd)), flush=True)
    return subprocess.run(list(map(str, cmd)), env=env, **kw)


def _venv(python: str, folder: Path, env: dict) -> Path:
    subprocess.run([python, "-m", "venv", str(folder)], check=True)
    py = folder / "bin" / "python"
    _run([py, "-m", "pip", "install", "-q", "--upgrade", "pip"], env=env, check=True)
    return py


def _clean_env() -> dict:
    """This process's environment without a lock of ours or a virtual environment's traces."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("PIP_CONSTRAINT", "PIP_BUILD_CONSTRAINT", "VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME")}
    return env


def _freeze(py: Path, env: dict) -> dict[str, str]:
    out = subprocess.run([py, "-m", "pip", "freeze", "--all", "--exclude-editable"], env=env, check=True,
                         capture_output=True, text=True).stdout
    versions = {}
    for line in out.splitlines():
        if "==" in line and not line.startswith("#"):
            name, version = line.split("==", 1)
            versions[normalize(name)] = version.strip()
    return versions


def _newest_setuptools(py: Path, env: dict) -> str:
    """The setuptools an isolated build takes today (the newest the build system's range admits)."""
    requires = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]["requires"]
    spec = next(s for s in requires if normalize(requirement(s)[0]) == "setuptools")
    _run([py, "-m", "pip", "install", "-q", "--upgrade", spec], env=env, check=True)
    return _freeze(py, env)["setuptools"]


def lock(names: list[str]) -> int:
    configurations = [m for m in MATRIX if not names or m[0] in names]
    unknown = set(names) - {m[0] for m in MATRIX}
    if unknown:
        print(f"pins: no configuration {', '.join(sorted(unknown))}; CI's are {', '.join(m[0] for m in MATRIX)}")
        return 2
    CONSTRAINTS.mkdir(exist_ok=True)
    for name, minor, _tier in configurations:
        python = find_python(minor)
        if python is None:
            print(f"pins: no Python {minor} on this machine: {name} not made again")
            continue
        print(f"== {name}: Python {minor} ({python})", flush=True)
        with tempfile.TemporaryDirectory(prefix="carcosim-pins-") as tmp:
            env = _clean_env()
            py = _venv(python, Path(tmp) / "venv", env)
            install = [py, "-m", "pip", "install", "-q", "-e", f"{ROOT}[all]"]
            if name.startswith("lowest"):
                floor_file = Path(tmp) / "floors.txt"
                floor_file.write_text("\n".join(floors()) + "\n")
                install += ["-c", floor_file]
            _run(install, env=env, check=True)
            versions = _freeze(py, env)
            versions["setuptools"] = _newest_setuptools(py, env)
            version = subprocess.run([py, "-c", "import platform; print(platform.python_version())"],
                                     capture_output=True, text=True, check=True).stdout.strip()
        versions.pop("wheel", None)
        lines = [f"# {name}: made by `python3 .ci/pins.py lock` on {time.strftime('%Y-%m-%d')} with Python {version};",
                 "# do not edit by hand. .ci/run installs under it (PIP_CONSTRAINT, PIP_BUILD_CONSTRAINT)."]
        lines += [f"{n}=={v}" for n, v in sorted(versions.items())]
        (CONSTRAINTS / f"{name}.txt").write_text("\n".join(lines) + "\n")
        print(f"   wrote .ci/constraints/{name}.txt ({len(versions)} packages)")
    return 0


def read_lock(name: str) -> dict[str, str]:
    versions = {}
    for line in (CONSTRAINTS / f"{name}.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            n, v = line.split("==", 1)
            versions[normalize(n)] = v.strip()
    return versions


def newest(minors: list[str]) -> int:
    minors = minors or claimed_pythons()
    names = [requirement(s)[0] + requirement(s)[1] for s in runtime_requirements()]
    names += [requirement(s)[0] for s in project()["optional-dependencies"]["test"]]
    failed, report = False, []
    for minor in minors:
        python = find_python(minor)
        if python is None:
            report.append(f"Python {minor}: not on this machine, not tried")
            continue
        print(f"== Python {minor} ({python}): the newest of everything", flush=True)
        with tempfile.TemporaryDirectory(prefix="carcosim-newest-") as tmp:
            env = _clean_env()
            py = _venv(python, Path(tmp) / "venv", env)
            bin_ = py.parent
            env["PATH"] = f"{bin_}{os.pathsep}{env.get('PATH', '')}"
            env["VIRTUAL_ENV"] = str(bin_.parent)
            steps = [("install", [py, "-m", "pip", "install", "-q", "--upgrade", "--upgrade-strategy", "eager",
                                  "--no-deps", "-e", str(ROOT)]),
                     ("install", [py, "-m", "pip", "install", "-q", "--upgrade", "--upgrade-strategy", "eager",
                                  *names])]
            results = []
            for step, cmd in steps:
                if _run(cmd, env=env, cwd=ROOT).returncode != 0:
                    results.append((step, False))
                    break
            else:
                versions = _freeze(py, env)
                lock_name = next((m[0] for m in MATRIX if m[1] == minor and m[0].startswith("upper")), None)
                locked = read_lock(lock_name) if lock_name and (CONSTRAINTS / f"{lock_name}.txt").is_file() else {}
                moved = [f"{n} {locked.get(n, '(new)')} -> {v}" for n, v in sorted(versions.items())
                         if n not in ("pip", "setuptools", "wheel") and locked.get(n) != v]
                report.append(f"Python {minor}: against {lock_name or 'no lock'}, "
                              f"{len(moved)} moved: " + ("; ".join(moved) or "none"))
                for step, cmd in (("ruff", [bin_ / "ruff", "check", "src", "tests", "benchmarks", "fmu_src", ".ci"]),
                                  ("mypy", [bin_ / "mypy", "src"]),
                                  ("fast tests", [py, "-m", "pytest", "-q", "-m", "not slow",
                                                  "-p", "no:cacheprovider"])):
                    results.append((step, _run(cmd, env=env, cwd=ROOT).returncode == 0))
            failed |= not all(ok for _, ok in results)
            report.append(f"Python {minor}: " + ", ".join(f"{s} {'passed' if ok else 'FAILED'}" for s, ok in results))
    print("\n== newest: what it found (nothing here changes a pin; `lock` and a commit do)")
    for line in report:
        print("  " + line)
    return 1 if failed else 0


def readme_commands() -> list[str]:
    """The first two commands of the README's first bash block (the main job, the tests), comments stripped."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"```bash\n(.*?)```", text, re.S)
    lines = (block.group(1) if block else "").splitlines()
    commands = [re.split(r"\s+#\s", line, maxsplit=1)[0].strip() for line in lines
                if line.strip() and not line.lstrip().startswith("#")]
    if len(commands) < 2:
        raise SystemExit("pins: the README must start with a bash block of two commands (the main job, the tests)")
    return commands[:2]


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    command, args = argv[0], argv[1:]
    if command == "pythons":
        for minor in claimed_pythons():
            print(f"Python {minor}: {find_python(minor) or 'not on this machine'}")
        return 0
    if command == "find" and len(args) == 1:
        python = find_python(args[0])
        if python is None:
            return 1
        print(python)
        return 0
    if command == "matrix":  # for .ci/run: a line per configuration, its name, Python and test command
        demo, tests = readme_commands()
        for name, minor, tier in MATRIX:
            print(f"{name}\t{minor}\t{tier}\t{tests}{TIERS[tier]}")
        return 0
    if command == "demo":  # for .ci/run: the README's main job
        print(readme_commands()[0])
        return 0
    if command == "lock":
        return lock(args)
    if command == "newest":
        return newest(args)
    print(f"pins: unknown command {' '.join(argv)!r}; see python3 .ci/pins.py --help", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
