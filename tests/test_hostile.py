"""Hostile and clumsy input: names that would become paths, archive bombs, numbers outside their domain.

Each test tries several variants of its class; the file that must not be written is not written, the run that
must not start does not start, the message names the culprit, and the CLI exits 2 without a traceback.
"""

import json
import os
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from carcosim.io.archives import MAX_MEMBERS, MAX_XML_BYTES, extract_archive
from carcosim.errors import CarcosimError, SspError
from carcosim.ssp import read_system


def _rewrite_ssp(src, dest, ssd_edit=None, extra=()):
    """A copy of the .ssp ``src`` with its SystemStructure.ssd edited and ``extra`` (name, bytes) members added."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "SystemStructure.ssd" and ssd_edit:
                data = ssd_edit(data.decode()).encode()
            zout.writestr(item, data)
        for name, data in extra:
            zout.writestr(name, data)
    return dest


@pytest.mark.parametrize("name", ["../../escaped", "/tmp/carcosim-absolute-escape", "sub/dir", "plant.x", "",
                                  "a b"])
def test_component_name_never_becomes_a_path(built, tmp_path, name):
    victim = tmp_path / "victim"
    victim.mkdir()
    bad_name = name.replace("/tmp/", str(tmp_path) + "/")
    ssp = _rewrite_ssp(built["ssp"], tmp_path / "bad.ssp",
                       lambda t: t.replace('Component name="plant"', f'Component name="{bad_name}"')
                       .replace('startElement="plant"', f'startElement="{bad_name}"')
                       .replace('endElement="plant"', f'endElement="{bad_name}"'))
    before = {p for p in tmp_path.rglob("*")}
    cwd = os.getcwd()
    os.chdir(victim)
    try:
        with pytest.raises(SspError) as e:
            read_system(ssp)
    finally:
        os.chdir(cwd)
    assert repr(bad_name) in str(e.value) or "not valid SSP" in str(e.value)
    assert {p for p in tmp_path.rglob("*")} == before  # nothing written anywhere under the test's folder
    assert not Path(str(tmp_path) + "/carcosim-absolute-escape.fmu").exists()


def test_two_components_with_one_name_are_refused(built, tmp_path):
    ssp = _rewrite_ssp(built["ssp"], tmp_path / "dup.ssp",
                       lambda t: t.replace('Component name="controller"', 'Component name="plant"'))
    with pytest.raises(SspError):
        read_system(ssp)


@pytest.mark.parametrize("member", ["../outside.txt", "/abs/outside.txt", "resources/../../outside.txt",
                                    "C:/outside.txt", "back\\slash.txt"])
def test_fmu_member_outside_its_folder_is_refused_and_nothing_extracted(tmp_path, member):
    fmu = tmp_path / "evil.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", "<x/>")
        z.writestr(member, "pwned")
    dest = tmp_path / "x" / "unzipped"
    dest.parent.mkdir()
    with pytest.raises(SspError) as e:
        extract_archive(fmu, dest)
    assert repr(member) in str(e.value)
    assert not dest.exists()
    assert not any(p.name == "outside.txt" for p in tmp_path.rglob("*"))


BOMB_READER = textwrap.dedent('''
    import sys, time
    from carcosim.errors import SspError
    from carcosim.ssp import read_system
    from carcosim.io.archives import extract_archive
    t = time.perf_counter()
    try:
        if sys.argv[2] == "ssp":
            read_system(sys.argv[1])
        else:
            extract_archive(sys.argv[1], sys.argv[3])
    except SspError as e:
        print("refused:", e)
    print("seconds", time.perf_counter() - t)
    # this program's own peak: VmHWM of its address space (ru_maxrss would carry over the peak of the process
    # that forked it, a test runner of any size, across the exec)
    hwm = next(line for line in open("/proc/self/status") if line.startswith("VmHWM:"))
    print("maxrss_mb", int(hwm.split()[1]) / 1024)
''')


def _zeros_member(z, name, size):
    info = zipfile.ZipInfo(name)
    info.compress_type = zipfile.ZIP_DEFLATED
    with z.open(info, "w", force_zip64=True) as f:
        block = bytes(1 << 20)
        for _ in range(size >> 20):
            f.write(block)


def _run_bomb(tmp_path, archive, kind):
    script = tmp_path / "bomb.py"
    script.write_text(BOMB_READER)
    proc = subprocess.run([sys.executable, str(script), str(archive), kind, str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    fields = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if " " in line)
    return fields, float(fields["seconds"]), float(fields["maxrss_mb"])


@pytest.mark.parametrize("kind", ["huge-ssd", "huge-ssv", "many-members"])
def test_ssp_bombs_are_refused_in_bounded_time_and_memory(built, tmp_path, kind):
    bomb = tmp_path / f"{kind}.ssp"
    if kind == "many-members":
        _rewrite_ssp(built["ssp"], bomb, extra=[(f"resources/junk{i}.txt", b"") for i in range(MAX_MEMBERS + 1)])
    else:
        with zipfile.ZipFile(built["ssp"]) as zin, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zout:
            target = "SystemStructure.ssd" if kind == "huge-ssd" else "resources/paper-ismc.plant.ssv"
            for item in zin.infolist():
                if item.filename != target:
                    zout.writestr(item, zin.read(item))
            _zeros_member(zout, target, MAX_XML_BYTES + (16 << 20))
    assert bomb.stat().st_size < 8 << 20  # a small file that would decompress to more than the limit
    fields, seconds, rss = _run_bomb(tmp_path, bomb, "ssp")
    assert "refused:" in fields, fields
    assert seconds < 20 and rss < 400, (seconds, rss)


@pytest.mark.slow
def test_fmu_bomb_is_refused_in_bounded_time_and_memory(tmp_path):
    bomb = tmp_path / "bomb.fmu"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", "<x/>")
        _zeros_member(z, "binaries/linux64/bomb.so", (1 << 30) + (1 << 20))
    fields, seconds, rss = _run_bomb(tmp_path, bomb, "fmu")
    assert "refused:" in fields and "more than" in fields["refused:"], fields
    assert seconds < 20 and rss < 400, (seconds, rss)
    assert not (tmp_path / "out").exists()


def test_a_model_description_over_the_xml_limit_is_refused_and_nothing_extracted(built, tmp_path):
    # valid XML, then whitespace past the limit: fmpy would parse all of it; extracted, it is an XML member and
    # has an XML member's limit (the run reads the model description from the extracted folder)
    fmu = tmp_path / "CarPlant.fmu"
    with zipfile.ZipFile(built["CarPlant"]) as zin, zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename != "modelDescription.xml":
                zout.writestr(item, zin.read(item))
        info = zipfile.ZipInfo("modelDescription.xml")
        info.compress_type = zipfile.ZIP_DEFLATED
        with zout.open(info, "w", force_zip64=True) as f:
            f.write(zin.read("modelDescription.xml"))
            spaces = b" " * (1 << 20)
            for _ in range((MAX_XML_BYTES >> 20) + 1):
                f.write(spaces)
    dest = tmp_path / "x" / "unzipped"
    dest.parent.mkdir()
    with pytest.raises(SspError, match=f"'modelDescription.xml' .*more than the {MAX_XML_BYTES}"):
        extract_archive(fmu, dest)
    assert not dest.exists()


def test_a_run_extracts_what_running_the_fmu_needs_and_leaves_the_rest(built, tmp_path):
    import fmpy

    from carcosim.cosim.slave import open_slave

    here = {"binaries/linux64/CarPlant.so", "binaries/x86_64-linux/CarPlant.so"}  # fmpy's names of this platform
    assert {f"binaries/{fmpy.platform}/CarPlant.so", f"binaries/{fmpy.platform_tuple}/CarPlant.so"} == here
    src = built["native"]["CarPlant"]
    fmu = tmp_path / "CarPlant.fmu"
    elsewhere = ["binaries/darwin64/CarPlant.dylib", "binaries/aarch64-linux/CarPlant.so",
                 "sources/extra.c", "documentation/extra.html"]
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, zin.read(item))
        for name in elsewhere + ["binaries/x86_64-linux/CarPlant.so", "binaries/notes.txt",
                                 "resources/table.csv"]:
            zout.writestr(name, b"not read by this test")
        members = set(zout.namelist())
    assert {"binaries/win64/CarPlant.dll", "sources/carcosim_core.c", "documentation/index.html"} <= members
    slave = open_slave("plant", fmu)
    try:
        slave.instantiate()  # the library it loaded is the one extracted
        kept = {p.relative_to(slave.unzipdir).as_posix() for p in Path(slave.unzipdir).rglob("*") if p.is_file()}
    finally:
        slave.close()
    assert kept == {"modelDescription.xml", "binaries/linux64/CarPlant.so", "binaries/x86_64-linux/CarPlant.so",
                    "binaries/notes.txt", "resources/table.csv"}, kept


# --- the CLI: bad numbers and names are refused before anything runs --------------------------------------------

def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "carcosim.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


@pytest.mark.slow
@pytest.mark.parametrize("args,culprit", [
    (["--step", "1e7", "--stop", "2"], "step"),
    (["--stop", "1e18"], "step"),
    (["--stop", "1e308"], "step"),
    (["--step", "1e-300"], "step"),
    (["--step", "0.0007"], "whole steps"),
    (["--stop", "20.0000001"], "whole steps"),
    (["--set", "plant.substeps=4294967299"], "plant.substeps"),
    (["--set", "plant.substeps=100000"], "plant.substeps"),
    (["--set", "plant.substeps=0"], "plant.substeps"),
    # the matched disturbance, the steering stop and the controller's declared domain
    (["--set", "plant.a_u2=nan"], "plant.a_u2"),
    (["--set", "plant.f_u1=inf"], "plant.f_u1"),
    (["--set", "plant.phi_max=-0.1"], "plant.phi_max"),
    (["--set", "plant.phi_max=1.5707963267948966"], "plant.phi_max"),
    (["--set", "plant.phi_max=0.1", "--set", "plant.phi0=0.2"], "plant.phi0"),
    (["--set", "controller.max_steering=0"], "controller.max_steering"),
    (["--set", "controller.max_steering=2"], "controller.max_steering"),
    (["--set", "controller.max_heading_error=4"], "controller.max_heading_error"),
    (["--set", "controller.min_w1=-1"], "controller.min_w1"),
    (["--set", "controller.min_w1=nan"], "controller.min_w1"),
])
def test_numbers_outside_their_domain_are_refused_before_the_run(built, tmp_path, args, culprit):
    out = tmp_path / "out"
    proc = _cli("run", "paper-ismc", "--ssp", str(built["ssp"]), "--out", str(out), *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert culprit in proc.stderr and "Traceback" not in proc.stderr
    assert not (out / "results.csv").exists() and not (out / "results.incomplete.csv").exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["../escaped", "/tmp/abs", "a/b", "..", ".hidden", ""])
def test_sweep_name_never_leaves_the_output_folder(built, tmp_path, name):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'name = "{name}"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n')
    before = set(tmp_path.parent.iterdir())
    proc = _cli("sweep", str(spec), "--ssp", str(built["ssp"]), cwd=tmp_path)
    assert proc.returncode == 2 and "name" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert set(tmp_path.parent.iterdir()) == before and not (tmp_path / "out").exists()


def test_shipped_ssp_is_private_to_the_worker_and_never_a_planted_file(tmp_path, built):
    from carcosim.sweep import runs as sweep

    data = Path(built["ssp"]).read_bytes()
    path = sweep._ssp_file(None, data)
    assert path.read_bytes() == data
    assert (path.parent.stat().st_mode & 0o777) == 0o700 and (path.stat().st_mode & 0o777) == 0o600
    assert sweep._ssp_file(None, data) == path  # one copy per process
    other = sweep._ssp_file(None, data + b"\0")
    assert other != path and other.read_bytes() == data + b"\0"


# --- silent corruption: a sweep's rows never mix two models, damaged rows are redone, bad modes refused ---------

SMALL = """
name = "small"
base = "{base}"
samples = 2
seed = 3
stop = 0.02
[vary]
"plant.a1" = {{ uniform = [1.0, 2.0] }}
"""


@pytest.mark.slow
def test_a_sweep_does_not_resume_over_another_model(built, tmp_path):
    from carcosim.errors import SweepError
    from carcosim.sweep import load_spec, run_sweep

    base = tmp_path / "base.toml"
    base.write_text('base = "paper-ismc"\n[set]\n"controller.M1" = 60.0\n')
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SMALL.format(base=base))
    out = tmp_path / "out"
    res = run_sweep(load_spec(spec_path), built["ssp"], out, progress=False)
    assert (res.ran, res.failed) == (2, 0)
    assert run_sweep(load_spec(spec_path), built["ssp"], out, progress=False).skipped == 2  # same inputs: resumes
    base.write_text('base = "paper-ismc"\n[set]\n"controller.M1" = 70.0\n')  # the base scenario changed
    with pytest.raises(SweepError, match="base scenario file"):
        run_sweep(load_spec(spec_path), built["ssp"], out, progress=False)
    base.write_text('base = "paper-ismc"\n[set]\n"controller.M1" = 60.0\n')
    other_ssp = tmp_path / "other.ssp"
    _rewrite_ssp(built["ssp"], other_ssp, extra=[("resources/extra.txt", b"another build")])
    with pytest.raises(SweepError, match="SSP file"):  # the FMUs (the .ssp) changed
        run_sweep(load_spec(spec_path), other_ssp, out, progress=False)


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["cut", "extra cell", "bad status"])
def test_a_damaged_middle_row_is_done_again(built, tmp_path, damage, capsys):
    from carcosim.sweep import load_spec, read_rows, run_sweep

    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SMALL.format(base="paper-ismc").replace("samples = 2", "samples = 3"))
    out = tmp_path / "out"
    run_sweep(load_spec(spec_path), built["ssp"], out, progress=False)
    lines = (out / "runs.csv").read_text().splitlines(keepends=True)
    middle = lines[2]
    lines[2] = {"cut": middle[: len(middle) // 2] + "\n", "extra cell": middle.rstrip("\n") + ",x,y\n",
                "bad status": middle.replace(",ok,", ",maybe,", 1)}[damage]
    (out / "runs.csv").write_text("".join(lines))
    res = run_sweep(load_spec(spec_path), built["ssp"], out, progress=False)
    assert (res.ran, res.skipped) == (1, 2)
    assert "line 3 is damaged" in capsys.readouterr().err
    rows = read_rows(out)
    assert [r["run"] for r in rows] == sorted({r["run"] for r in rows}) and len(rows) == 3
    assert all(r["status"] == "ok" for r in rows)


@pytest.mark.parametrize("mode_line,culprit", [('"controller.ismc" = "maybe"', "controller.ismc"),
                                               ('"plant.L" = 0.0', "plant.L"),
                                               ('"plant.substeps" = 1.5', "plant.substeps")])
def test_a_mode_with_a_bad_value_is_refused_at_load(built, tmp_path, mode_line, culprit):
    spec = tmp_path / "spec.toml"
    spec.write_text(f'name = "m"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n[modes.bad]\n{mode_line}\n')
    proc = _cli("sweep", str(spec), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2 and culprit in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "out" / "runs.csv").exists()


@pytest.mark.parametrize("edit,culprit", [
    (lambda t: t.replace('<ssd:Connection startElement="controller" startConnector="u2" endElement="plant" '
                         'endConnector="u2"/>',
                         '<ssd:Connection startElement="controller" startConnector="u2" endElement="plant" '
                         'endConnector="u2"/><ssd:Connection startElement="controller" startConnector="u1" '
                         'endElement="plant" endConnector="u2"/>'), "two drivers"),
])
def test_an_input_with_two_drivers_is_refused(built, tmp_path, edit, culprit):
    with pytest.raises(SspError, match=culprit):
        read_system(_rewrite_ssp(built["ssp"], tmp_path / "bad.ssp", edit))


@pytest.mark.parametrize("param,value,culprit", [("L", "0.0", "plant.L"), ("substeps", "0", "plant.substeps"),
                                                 ("theta0", "2.0", "plant.theta0"), ("L", "NaN", "plant.L"),
                                                 ("a1", "INF", "plant.a1")])
def test_parameter_sets_inside_an_ssp_are_validated_at_load(built, tmp_path, param, value, culprit):
    with zipfile.ZipFile(built["ssp"]) as z:
        ssv = z.read("resources/paper-ismc.plant.ssv").decode()
    import re

    ssv = re.sub(rf'(<ssv:Parameter name="{param}"><ssv:\w+ value=")[^"]*', rf"\g<1>{value}", ssv)
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(built["ssp"]) as zin, zipfile.ZipFile(bad, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, ssv.encode() if item.filename == "resources/paper-ismc.plant.ssv" else data)
    with pytest.raises(SspError, match=culprit):
        read_system(bad)


# --- crashes and tracebacks: one line and exit 2 instead --------------------------------------------------------

def _bad_fmu(src, dest, kind):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if kind == "no-binary" and item.filename.startswith("binaries/linux64/"):
                continue
            if kind == "no-resources" and item.filename.startswith("resources/"):
                continue
            if kind == "no-model-description" and item.filename == "modelDescription.xml":
                continue
            if kind.startswith("identifier") and item.filename == "modelDescription.xml":
                bad = {"identifier-path": "../../../tmp/x", "identifier-abs": "/tmp/x"}[kind]
                data = data.replace(b'modelIdentifier="CarPlant"', f'modelIdentifier="{bad}"'.encode())
            zout.writestr(item, data)
    return dest


@pytest.mark.slow
@pytest.mark.parametrize("kind,culprit", [("no-binary", "no binary for this platform"),
                                          ("identifier-path", "not a C identifier"),
                                          ("identifier-abs", "not a C identifier"),
                                          ("no-resources", "plant"),
                                          ("no-model-description", "has no modelDescription.xml")])
def test_a_broken_fmu_in_an_ssp_is_one_line_not_a_crash(built, tmp_path, kind, culprit):
    fmu = _bad_fmu(built["CarPlant"], tmp_path / "CarPlant.fmu", kind)
    ssp = tmp_path / "bad.ssp"
    with zipfile.ZipFile(built["ssp"]) as zin, zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item, fmu.read_bytes() if item.filename == "resources/CarPlant.fmu" else zin.read(item))
    proc = _cli("run", "paper-ismc", "--ssp", str(ssp), "--out", str(tmp_path / "out"), "--stop", "0.01",
                cwd=tmp_path)
    assert proc.returncode in (1, 2) and culprit in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and proc.returncode > 0
    proc = _cli("validate", str(fmu), cwd=tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr + proc.stdout


@pytest.mark.parametrize("out", ["a-file", "/proc/carcosim-cannot-write-here"])
def test_an_output_folder_that_cannot_be_one_is_one_line(built, tmp_path, out):
    (tmp_path / "a-file").write_text("not a folder")
    proc = _cli("run", "paper-ismc", "--ssp", str(built["ssp"]), "--out", out, "--stop", "0.01", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and out in proc.stderr, proc.stderr
    assert (tmp_path / "a-file").read_text() == "not a folder"


# --- a misspelt choice is refused at every entry point ----------------------------------------------------------

@pytest.mark.parametrize("bad", ["gauss_seidel", "Jacobi", "", "gs"])
def test_a_misspelt_coupling_is_refused_everywhere(built, tmp_path, bad, open_system):
    from carcosim.cosim import Execution, RunSettings
    from carcosim.reference import simulate_sampled
    from carcosim.scenarios import BUILTIN

    with pytest.raises(CarcosimError, match="coupling"):
        RunSettings(coupling=bad)
    with pytest.raises(CarcosimError, match="coupling"):
        Execution(open_system(), bad)
    with pytest.raises(CarcosimError, match="coupling"):
        simulate_sampled(BUILTIN["paper-ismc"].with_settings(stop=0.01), coupling=bad)
    proc = _cli("run", "paper-ismc", "--ssp", str(built["ssp"]), "--coupling", bad, "--out", str(tmp_path / "o"),
                cwd=tmp_path)
    assert proc.returncode == 2 and "coupling" in proc.stderr and "Traceback" not in proc.stderr
    spec = tmp_path / "spec.toml"
    spec.write_text(f'name = "c"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\ncoupling = "{bad}"\n')
    proc = _cli("sweep", str(spec), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "s"), cwd=tmp_path)
    assert proc.returncode == 2 and "coupling" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("text,culprit", [
    ('samples = 2000000\n[vary]\n"plant.a1" = { uniform = [1.0, 2.0] }\n', "runs, more than"),
    ('samples = 1000\n[vary]\n"plant.a1" = { grid = [' + ", ".join(["1.0"] * 1001) + "] }\n", "runs, more than"),
])
def test_a_sweep_planning_too_many_runs_is_refused(built, tmp_path, text, culprit):
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "big"\nbase = "paper-ismc"\nstop = 0.01\n' + text)
    proc = _cli("sweep", str(spec), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2 and culprit in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.parametrize("workers", ["0", "100000", "-3", "two"])
def test_a_number_of_workers_outside_its_range_is_refused(built, tmp_path, workers):
    spec = tmp_path / "spec.toml"
    spec.write_text('name = "w"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n')
    proc = _cli("sweep", str(spec), "--ssp", str(built["ssp"]), "--workers", workers, cwd=tmp_path)
    assert proc.returncode == 2 and "--workers" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


@pytest.mark.slow
@pytest.mark.parametrize("override,named", [("controller.tf=-1", "controller.tf"), ("plant.a1=nan", "plant.a1"),
                                            ("controller.x_final=0", "controller.x_final"),
                                            ("plant.f3=inf", "plant.f3")])
def test_errors_name_what_the_user_wrote(built, tmp_path, override, named):
    """The core names these path.tf, perturbation.a1, ...; the CLI, a scenario file and a sweep's mode say what the
    user wrote."""
    proc = _cli("run", "paper-ismc", "--ssp", str(built["ssp"]), "--set", override, "--out", str(tmp_path / "o"),
                cwd=tmp_path)
    assert proc.returncode == 2 and f"error: {named} " in proc.stderr, proc.stderr
    key, value = override.split("=")
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'base = "paper-ismc"\n[set]\n"{key}" = "{value}"\n')
    proc = _cli("run", str(scenario), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "o2"), cwd=tmp_path)
    assert proc.returncode == 2 and f"{named} " in proc.stderr and "path." not in proc.stderr, proc.stderr
    spec = tmp_path / "spec.toml"
    spec.write_text(f'name = "n"\nbase = "paper-ismc"\nsamples = 1\nstop = 0.01\n[modes.m]\n"{key}" = "{value}"\n')
    proc = _cli("sweep", str(spec), "--ssp", str(built["ssp"]), "--out", str(tmp_path / "o3"), cwd=tmp_path)
    assert proc.returncode == 2 and f"{named} " in proc.stderr and "perturbation." not in proc.stderr, proc.stderr


# --- validate: each check named, for FMUs and .ssp files --------------------------------------------------------

def _edit_ssp(src, dest, ssd=None, drop=(), replace=None):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = zin.read(item)
            if ssd and item.filename == "SystemStructure.ssd":
                data = ssd(data.decode()).encode()
            if replace and item.filename in replace:
                data = replace[item.filename](data)
            zout.writestr(item, data)
    return dest


def test_validate_lists_every_check_of_good_files(built, tmp_path):
    proc = _cli("validate", str(built["CarPlant"]), str(built["ssp"]), "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout)
    fmu, ssp = report[str(built["CarPlant"])], report[str(built["ssp"])]
    assert [c["check"] for c in fmu] == ["archive", "model description", "fmpy validation", "interfaces", "binary",
                                         "exports", "smoke run (co-simulation)", "FMU state",
                                         "calls out of their state", "instantiate and free", "host process",
                                         "reference", "reference x", "reference y", "reference theta", "reference phi"]
    assert [c["check"] for c in ssp] == ["archive", "system structure", "component plant", "component controller",
                                         "connectors", "units", "parameter bindings"]
    assert all(c["status"] == "pass" for c in fmu + ssp)


@pytest.mark.slow
@pytest.mark.parametrize("case,check,culprit", [
    ("dangling connection", "system structure", "no connector 'nope'"),
    ("unit mismatch", "units", "plant.x: the connector's unit 'rad' and its FMU variable's unit 'm'"),
    ("unknown parameter", "system structure", "wheelbase"),
    ("missing FMU", "system structure", "resources/CarPlant.fmu"),
    ("broken modelDescription", "model description", "modelDescription.xml is not well-formed XML"),
])
def test_validate_names_what_is_broken(built, tmp_path, case, check, culprit):
    ssv = "resources/paper-ismc.plant.ssv"
    if case == "broken modelDescription":
        target = _bad_md(built["CarPlant"], tmp_path / "broken.fmu")
    else:
        edits = {
            "dangling connection": dict(ssd=lambda t: t.replace('endElement="controller" endConnector="phi"',
                                                                'endElement="controller" endConnector="nope"')),
            "unit mismatch": dict(ssd=lambda t: t.replace(
                '<ssd:Connector name="x" kind="output"><ssc:Real unit="m"/>',
                '<ssd:Connector name="x" kind="output"><ssc:Real unit="rad"/>')),
            "unknown parameter": dict(replace={ssv: lambda d: d.replace(
                b"</ssv:Parameters>", b'<ssv:Parameter name="wheelbase"><ssv:Real value="1.0"/></ssv:Parameter>'
                b"</ssv:Parameters>")}),
            "missing FMU": dict(drop={"resources/CarPlant.fmu"}),
        }[case]
        target = _edit_ssp(built["ssp"], tmp_path / "broken.ssp", **edits)
    proc = _cli("validate", str(target), "--no-smoke", cwd=tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    failed = [line for line in proc.stdout.splitlines() if line.strip().startswith("FAIL")]
    assert any(f"FAIL {check}:" in line and culprit in line for line in failed), proc.stdout


def _bad_md(src, dest):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            zout.writestr(item, b"<fmiModelDescription" if item.filename == "modelDescription.xml" else data)
    return dest


def test_a_parameter_set_reads_the_same_with_comments_and_refuses_external_entities(tmp_path):
    from carcosim.ssp import read_ssv

    shipped = Path(__file__).resolve().parent.parent / "ssp" / "parameters" / "paper-ismc.plant.ssv"
    text = shipped.read_text()
    values = read_ssv(shipped)
    # comments and processing instructions anywhere, also first inside a parameter: not its value
    noisy = re.sub(r'(<ssv:Parameter name="[^"]*">)', r"\1<!-- a note --><?tool x?>", text)
    noisy = noisy.replace("<ssv:Parameters>", "<ssv:Parameters><!-- the values -->")
    assert noisy != text
    (tmp_path / "noisy.ssv").write_text(noisy)
    assert read_ssv(tmp_path / "noisy.ssv") == values
    # an external entity is not loaded: the file is refused, naming it
    secret = tmp_path / "secret.txt"
    secret.write_text("1.5")
    hostile = text.replace("<?xml version=\"1.0\" encoding=\"UTF-8\"?>", "")
    hostile = f'<!DOCTYPE x [<!ENTITY e SYSTEM "{secret.as_uri()}">]>' + re.sub(r'value="[^"]*"', 'value="&e;"',
                                                                                hostile, count=1)
    (tmp_path / "hostile.ssv").write_text(hostile)
    with pytest.raises(SspError, match="hostile.ssv: not a readable parameter set"):
        read_ssv(tmp_path / "hostile.ssv")


def test_member_names_split_as_pathlib_splits_them():
    # the archives' own split of a member name (io.archives.member_parts) against PurePosixPath's, on every
    # relative name of up to five components among these, with and without a trailing slash
    import itertools
    from pathlib import PurePosixPath

    from carcosim.io.archives import member_parts

    names = ["/".join(c) + trail for k in range(1, 6) for c in itertools.product(["a", ".", "..", "...", "", "b.c"],
                                                                                     repeat=k) for trail in ("", "/")]
    relative = [n for n in names if not n.startswith("/")]
    assert len(relative) > 10000
    assert all(member_parts(n) == PurePosixPath(n).parts for n in relative)


_X_TO_X = '<ssd:Connection startElement="plant" startConnector="x" endElement="controller" endConnector="x"/>'


@pytest.mark.parametrize("what", ["MappingTransformation", "ParameterMapping"])
def test_what_the_master_does_not_apply_is_a_warning_to_validate_and_a_refusal_to_run(built, tmp_path, what):
    # valid SSP 1.0 that carcosim's master would compute otherwise than it describes: the run refuses it naming
    # what and where, validate passes it with a warning, and nothing is silently dropped (a LinearTransformation
    # is applied now: tests/test_anyssp.py)
    if what == "MappingTransformation":
        def edit(t):
            return t.replace(_X_TO_X, _X_TO_X[:-2] + '><ssc:EnumerationMappingTransformation><ssc:MapEntry '
                             'source="a" target="b"/></ssc:EnumerationMappingTransformation></ssd:Connection>')
        culprit = "connection plant.x -> controller.x has a EnumerationMappingTransformation"
    elif what == "ParameterMapping":
        def edit(t):
            return t.replace('<ssd:ParameterBinding source="resources/paper-ismc.plant.ssv"/>',
                             '<ssd:ParameterBinding source="resources/paper-ismc.plant.ssv">'
                             '<ssd:ParameterMapping source="resources/names.ssm"/></ssd:ParameterBinding>')
        culprit = "component 'plant': a ParameterMapping"
    ssp = _rewrite_ssp(built["ssp"], tmp_path / "unapplied.ssp", edit)
    assert edit(zipfile.ZipFile(built["ssp"]).read("SystemStructure.ssd").decode()) != \
        zipfile.ZipFile(built["ssp"]).read("SystemStructure.ssd").decode()  # the edit took
    system = read_system(ssp)
    try:
        assert len(system.unapplied) == 1 and culprit in system.unapplied[0]
    finally:
        system.close()
    run = subprocess.run([sys.executable, "-m", "carcosim.cli", "run", "paper-ismc", "--ssp", str(ssp), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True)
    assert run.returncode == 2 and culprit in run.stderr and "does not apply" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and not (tmp_path / "out" / "results.csv").exists()
    check = subprocess.run([sys.executable, "-m", "carcosim.cli", "validate", str(ssp), "--json"],
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr
    [checks] = json.loads(check.stdout).values()
    warned = [c for c in checks if c["check"] == "not applied"]
    assert len(warned) == 1 and warned[0]["status"] == "warn" and culprit in warned[0]["detail"]


def _after_open_tag(text: str, tag: str, insert: bytes) -> bytes:
    cut = text.index(">", text.index(tag)) + 1
    return text[:cut].encode() + insert + text[cut:].encode()


@pytest.mark.parametrize("where", ["bound .ssv", "referenced signal dictionary", "model description of an FMU",
                                   "model description, validated", "model description, its .ssp validated"])
def test_a_comment_bomb_in_a_member_of_the_ssp_costs_no_tree(built, tmp_path, where):
    # 60 MB of empty comments (9 million nodes in a tree that keeps comments: 1.4 GB measured when fmpy's reader
    # parsed the bound .ssv whole, 2.9 GB when the master and then fmpy parsed the model description) in a 0.3 MB
    # .ssp: a bound .ssv or a model description is read within the XML limit and parsed without its comments; a
    # signal dictionary, which carcosim does not use, is not read at all
    import io

    bomb = b"<!---->" * ((60 << 20) // 7)
    with zipfile.ZipFile(built["ssp"]) as z:
        ssv = z.read("resources/paper-ismc.plant.ssv").decode()
        fmu = z.read("resources/CarPlant.fmu")
    edit = None
    if where == "bound .ssv":
        member, data = "resources/paper-ismc.plant.ssv", _after_open_tag(ssv, "<ssv:ParameterSet", bomb)
    elif where.startswith("model description"):
        member, data = "resources/CarPlant.fmu", io.BytesIO()
        with zipfile.ZipFile(io.BytesIO(fmu)) as fin, zipfile.ZipFile(data, "w", zipfile.ZIP_DEFLATED) as fout:
            for item in fin.infolist():
                body = fin.read(item)
                if item.filename == "modelDescription.xml":
                    body = _after_open_tag(body.decode(), "<fmiModelDescription", bomb)
                fout.writestr(item.filename, body, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
        data = data.getvalue()
    else:
        member, data = "resources/signals.ssb", b"<?xml version='1.0'?>" + bomb + b"<x/>"

        def edit(t):
            return t.replace("</ssd:Connections>", '</ssd:Connections><ssd:SignalDictionaries>'
                             '<ssd:SignalDictionary name="signals" source="resources/signals.ssb"/>'
                             '</ssd:SignalDictionaries>')
    ssp = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(built["ssp"]) as zin, zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename != member:
                body = zin.read(item)
                zout.writestr(item, edit(body.decode()).encode() if edit and item.filename.endswith(".ssd") else body)
        zout.writestr(member, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    assert ssp.stat().st_size < 1 << 20
    args = ["run", "paper-ismc", "--ssp", str(ssp), "--stop", "0.1", "--out", str(tmp_path / "out"), "--quiet"]
    if where == "model description, validated":  # the FMU itself, every check but the smoke run (a child's)
        (tmp_path / "CarPlant.fmu").write_bytes(data)
        args = ["validate", "--no-smoke", str(tmp_path / "CarPlant.fmu")]
    elif where == "model description, its .ssp validated":
        args = ["validate", "--no-smoke", str(ssp)]
    # the command's own peak memory, VmHWM of its process (ru_maxrss, from wait4 or RUSAGE_CHILDREN, would count
    # the RSS of the test worker that forked it: over 600 MB late in a test run)
    peak = tmp_path / "vmhwm"
    probe = ("import atexit, sys\n"
             "def _peak(into=sys.argv[1]):\n"
             "    with open('/proc/self/status') as f:\n"
             "        kib = next(line.split()[1] for line in f if line.startswith('VmHWM:'))\n"
             "    open(into, 'w').write(kib)\n"
             "atexit.register(_peak)\n"
             "sys.argv = ['carcosim'] + sys.argv[2:]\n"
             "from carcosim.cli import main\n"
             "main()\n")
    proc = subprocess.run([sys.executable, "-c", probe, str(peak), *args], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert int(peak.read_text()) < 600_000  # KiB: no tree of the comments


def test_a_model_description_goes_to_fmpy_as_it_is_unless_it_holds_a_hostile_number_of_comments():
    # as it is (fmpy's line numbers exact) up to KEPT_COMMENTS comments; beyond, written again without them and
    # otherwise the same document; malformed XML as it is, for its reader to report
    from lxml import etree

    from carcosim._private import KEPT_COMMENTS, without_comments

    few = b'<?xml version="1.0"?>\n<a x="1">\n<!-- one\nline -->\n<b y="&lt;"/>' + b"<!---->" * 3 + b"</a>"
    assert without_comments(few) is few
    many = (b'<?xml version="1.0"?>\n<!DOCTYPE a [<!ENTITY e "E">]>\n<a x="1"><b y="&lt;">&e;</b>'
            + b"<!---->" * (KEPT_COMMENTS + 1) + b"<c/></a>")
    again = without_comments(many)
    assert b"<!--" not in again and len(again) < 300
    parsed = etree.fromstring(again)
    assert [(e.tag, dict(e.attrib), e.text) for e in parsed.iter()] == \
        [("a", {"x": "1"}, None), ("b", {"y": "<"}, "E"), ("c", {}, None)]
    broken = b"<a>" + b"<!---->" * (KEPT_COMMENTS + 1)
    assert without_comments(broken) is broken
