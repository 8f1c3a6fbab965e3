"""The package's shape: no import cycle between carcosim's modules (imports inside functions included), and the
pure core imports nothing but the standard library and itself."""

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parent.parent / "src" / "carcosim"


def _modules():
    mods = {}
    for f in SRC.rglob("*.py"):
        parts = f.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = f
    return mods


def import_graph():
    """``{module: {carcosim modules it imports}}``, from every import statement, at any depth."""
    mods = _modules()
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        package = m if f.name == "__init__.py" else m.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                names = [target] + [f"{target}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            if isinstance(node, ast.ImportFrom):  # "from pkg import mod": the module, not pkg/__init__
                modules = [n for n in names[1:] if n in mods]
                names = modules if modules else names[:1]
            # a module importing its own package (``from . import x`` of a non-module x) is no dependency on it
            graph[m] |= {n for n in names if n in mods and n != m and not m.startswith(n + ".")}
    return graph


def cycles(graph):
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle():
    assert cycles(import_graph()) == []


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_core_imports_only_the_standard_library_and_itself():
    for f in (SRC / "core").glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                top = node.module.split(".")[0]
            elif isinstance(node, ast.Import):
                top = node.names[0].name.split(".")[0]
            else:
                continue
            assert top in sys.stdlib_module_names or top == "__future__", f"{f.name} imports {top}"


def test_every_public_function_documents_its_parameters():
    """Numpydoc: a public function (in its module's ``__all__``) of two or more arguments says what they are."""
    import importlib
    import inspect
    import pkgutil

    import carcosim

    missing = []
    for info in pkgutil.walk_packages(carcosim.__path__, "carcosim."):
        if info.name.endswith("_steploop"):
            continue
        module = importlib.import_module(info.name)
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name, None)
            if (inspect.isfunction(obj) and obj.__module__ == module.__name__
                    and len(inspect.signature(obj).parameters) >= 2 and "Parameters\n" not in (obj.__doc__ or "")):
                missing.append(f"{info.name}.{name}")
    assert not missing, missing


def test_the_lazy_packages_export_what_they_declare():
    """carcosim.fmu and carcosim.analysis import some of their names on first use: every name of ``__all__``
    resolves, to the object of the module that defines it, and ``dir()`` lists it."""
    import importlib

    for package in ("carcosim.fmu", "carcosim.analysis"):
        mod = importlib.import_module(package)
        for name in mod.__all__:
            value = getattr(mod, name)
            assert name in dir(mod)
            if hasattr(value, "__module__") and callable(value):
                assert value.__module__.startswith(package + "."), (package, name)
        try:
            mod.no_such_name  # noqa: B018
        except AttributeError as e:
            assert "no_such_name" in str(e)
        else:
            raise AssertionError(f"{package}.no_such_name resolved")


@pytest.mark.parametrize("flavour", ["python", "native"])
def test_a_run_imports_neither_the_builder_nor_the_report(built, tmp_path, flavour):
    """`carcosim run` loads what a run needs (start-up time): not the FMU builder, the native builder, the report,
    the plots, the TOML parser, matplotlib or scipy; for the native FMUs (--native) neither, nor the traceback module
    (the pythonfmu FMUs' own Python imports it)."""
    import subprocess

    unwanted = ["carcosim.fmu.build", "carcosim.fmu.native", "carcosim.analysis.report", "carcosim.analysis.plots",
                "tomllib", "matplotlib", "scipy"]
    if flavour == "python":
        where = ["--ssp", str(built["ssp"])]
    else:
        where = ["--native", "--build", str(Path(built["ssp"]).parent)]
        unwanted.append("traceback")
    code = ("import sys; from carcosim.cli import main; "
            f"status = main(['run', 'nominal', '--stop', '0.01', *{where!r}, '--out', {str(tmp_path)!r}, '--quiet']); "
            f"print(status, ' '.join(m for m in {unwanted!r} if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1] == "0"


SIGNAL_CALLS = {"signal", "pthread_sigmask", "raise_signal", "pthread_kill", "prctl", "siginterrupt"}


def test_signal_handling_lives_in_interrupts_alone():
    """Handlers, masks, re-sent signals, the die-with-parent call and the unraisable hook are set in
    carcosim/interrupts.py only (issue 27: they were spread over twelve modules with four mechanisms)."""
    offenders = []
    for name, f in _modules().items():
        if name == "carcosim.interrupts":
            continue
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr in SIGNAL_CALLS:
                offenders.append(f"{name}:{node.lineno} .{node.func.attr}()")
            if isinstance(node, ast.Attribute) and node.attr in ("unraisablehook", "excepthook") \
                    and isinstance(node.ctx, ast.Store):
                offenders.append(f"{name}:{node.lineno} sys.{node.attr} =")
    assert offenders == []


# --- the FMU side: two FMI layers side by side over one contract ----------------------------------------------------

FMU_SRC = SRC.parent.parent / "fmu_src"
LAYERS = {"2": FMU_SRC / "contract" / "fmi2_layer.c", "3": FMU_SRC / "contract" / "fmi3_layer.c"}
# below the layers: no FMI version's calls, types or words (the layer passes its call's name and its dialect)
NEUTRAL = [FMU_SRC / "contract" / "cc_contract.h", FMU_SRC / "contract" / "cc_core.c",
           FMU_SRC / "native" / "native_model.h", FMU_SRC / "native" / "native_model.c",
           FMU_SRC / "python_runtime" / "python_model.c", *sorted(FMU_SRC.glob("native/*/model.[ch]"))]


def _c_code(path: Path) -> str:
    """A C file without its comments (string literals kept)."""
    import re

    return re.sub(r"/\*.*?\*/|//[^\n]*", " ", path.read_text(encoding="utf-8"), flags=re.S)


def _includes(path: Path) -> list:
    import re

    return re.findall(r'^\s*#\s*include\s*[<"]([^>"]+)[>"]', _c_code(path), flags=re.M)


def _strings(path: Path) -> list:
    import re

    return re.findall(r'"((?:[^"\\\n]|\\.)*)"', _c_code(path))


def _standard_words(text: str, version: str) -> list:
    """The names and words of FMI ``version`` ("2" or "3") in ``text``: its calls and types (fmi2..., fmi3...) and
    the standard's name ("FMI 2.0")."""
    import re

    return re.findall(rf"\bfmi{version}\w*|FMI {version}\.0", text)


def test_each_fmi_layer_includes_its_own_standard_and_the_contract_only():
    """A layer stands beside the other, never over it: no layer includes another layer, an implementation or the
    other standard's headers (the FMI 3.0 layer once included the FMI 2.0 one whole)."""
    for version, layer in LAYERS.items():
        own = {f"fmi{version}Functions.h", "cc_contract.h"}
        local = [h for h in _includes(layer) if h.endswith((".h", ".c")) and "/" not in h and h[0].islower()
                 and h not in {"stdarg.h", "stdbool.h", "stdio.h", "stdlib.h", "string.h", "stdint.h", "math.h"}]
        assert set(local) <= own, (layer.name, local)
    for path in [*LAYERS.values(), *NEUTRAL]:
        assert not [h for h in _includes(path) if h.endswith(".c")], path  # no implementation included anywhere


def test_no_layer_names_the_other_standard_and_nothing_below_them_names_either():
    """Every message a layer logs is in its own standard's words (no FMI 2.0 call named in an FMI 3.0 message, and the
    other way round: nothing is rewritten on the way), and the core, the implementations and the models name no FMI
    call, type or version at all."""
    for version, layer in LAYERS.items():
        other = "3" if version == "2" else "2"
        leaked = [s for s in _strings(layer) if _standard_words(s, other)]
        assert not leaked, (layer.name, leaked)
        assert not _standard_words(_c_code(layer).replace(f"fmi{version}", ""), other), layer.name
    for path in NEUTRAL:
        # the Python slave protocol's attribute of a refusal is named fmi2_status (pythonfmu's, the slaves'): a name
        # of that protocol, not of an FMI call
        code = _c_code(path).replace('"fmi2_status"', '""').replace("s_fmi2_status", "s_status")
        found = _standard_words(code, "2") + _standard_words(code, "3")
        assert not found, (path.relative_to(FMU_SRC), sorted(set(found)))


def test_the_layer_checks_would_catch_a_leak(tmp_path):
    """The two checks above fail on the shapes they forbid: a layer that includes the other, a message in the other
    standard's words."""
    bad = tmp_path / "fmi3_layer.c"
    bad.write_text('#include "fmi2_layer.c"\nstatic const char *m = "fmi2DoStep: refused";\n')
    assert "fmi2_layer.c" in _includes(bad)
    assert _standard_words(_strings(bad)[-1], "2") == ["fmi2DoStep"]
