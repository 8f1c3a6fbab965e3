"""The command line as a newcomer meets it: no surprises in its options, messages and exit statuses."""

import os
import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "carcosim.cli"]


def _cli(*args, cwd, env=None):
    import os

    return subprocess.run(CLI + [str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=300,
                          env={**os.environ, **(env or {})})


@pytest.mark.parametrize("how", [["--debug"], []])
def test_debugging_shows_the_traceback_and_keeps_the_exit_status(tmp_path, how):
    env = {} if how else {"CARCOSIM_DEBUG": "1"}
    plain = _cli("run", "nope", cwd=tmp_path)
    debug = _cli(*how, "run", "nope", cwd=tmp_path, env=env)
    assert plain.returncode == debug.returncode == 2
    assert "Traceback" not in plain.stderr and "Traceback" in debug.stderr
    assert plain.stderr.strip().splitlines()[-1] == debug.stderr.strip().splitlines()[-1]


def test_a_space_instead_of_the_equals_sign_in_set_is_named(tmp_path):
    proc = _cli("run", "paper-ismc", "--set", "plant.L", "1.2", cwd=tmp_path)
    assert proc.returncode == 2
    assert "--set: takes INSTANCE.PARAM=VALUE in one argument" in proc.stderr and "'plant.L'" in proc.stderr


def test_no_progress_bar_when_stderr_is_no_terminal(built, tmp_path):
    proc = _cli("run", "paper-ismc", "--ssp", built["ssp"], "--stop", "0.5", "--out", tmp_path / "o", cwd=tmp_path)
    assert proc.returncode == 0 and "\r" not in proc.stderr and "step/s" not in proc.stderr, proc.stderr
    asked = _cli("run", "paper-ismc", "--ssp", built["ssp"], "--stop", "0.5", "--out", tmp_path / "o", cwd=tmp_path,
                 env={"CARCOSIM_PROGRESS": "1"})
    assert asked.returncode == 0 and "step/s" in asked.stderr


def test_check_on_a_reference_says_which_checks_do_not_apply(tmp_path):
    assert _cli("reference", "paper-ismc", "--stop", "0.5", "--out", tmp_path / "r", cwd=tmp_path).returncode == 0
    proc = _cli("check", tmp_path / "r", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert "N/A  fmi_calls_ok: not applicable: a reference simulation calls no FMU" in lines
    assert "N/A  agrees_with_reference: not applicable: this folder is the reference itself" in lines
    assert not any(line.startswith("PASS fmi_calls_ok") or line.startswith("PASS agrees_with") for line in lines)


def test_check_on_a_failed_run_gives_the_time_once(built, tmp_path):
    out = tmp_path / "o"
    proc = _cli("run", "paper-ismc", "--ssp", built["ssp"], "--set", "plant.a4=3.0", "--stop", "3", "--out", out,
                "--quiet", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    check = _cli("check", out, cwd=tmp_path)
    assert check.returncode == 2 and check.stderr.count("at t =") == 1, check.stderr


def test_native_runs_from_the_build_folder_the_user_made(built, tmp_path):
    import shutil

    build = tmp_path / "b"
    shutil.copytree(built["native"]["ssp"].parent, build / "native")
    proc = _cli("run", "paper-ismc", "--native", "--build", build, "--stop", "0.5", "--out", tmp_path / "o",
                cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    missing = _cli("run", "paper-ismc", "--native", "--build", tmp_path / "nowhere", "--out", tmp_path / "o2",
                   cwd=tmp_path)
    assert missing.returncode == 2 and "--build" in missing.stderr and "Traceback" not in missing.stderr


@pytest.mark.parametrize("command", ["build", "validate", "reference", "run", "check", "plot", "sweep", "study",
                                     "demo"])
def test_every_command_describes_itself_in_its_help(tmp_path, command):
    proc = _cli(command, "--help", cwd=tmp_path)
    assert proc.returncode == 0
    usage, _, rest = proc.stdout.partition("\n\n")
    description = rest.split("\n\n")[0]
    assert description and not description.startswith(("positional", "options")), proc.stdout
    assert "Exit status:" in proc.stdout


@pytest.mark.parametrize("command", ["build", "validate", "reference", "run", "check", "plot", "sweep", "study",
                                     "demo"])
def test_a_command_parser_built_alone_parses_helps_and_errs_as_the_whole_one(command, capsys):
    """main builds the parser of the one command its line starts with: the same help, defaults and errors."""
    import contextlib

    from carcosim.cli import build_parser

    def outcome(parser, words):
        with contextlib.suppress(SystemExit):
            parsed = vars(parser.parse_args(words))
            return {k: v for k, v in parsed.items() if k != "func"}, parsed["func"].__name__
        return capsys.readouterr()

    for words in ([command, "--help"], [command, "--no-such-option"], [command, "a", "b", "c", "d"], [command],
                  [command, "x", "--out", "o", "--quiet"], [command, "--workers", "0", "x"]):
        alone, whole = outcome(build_parser(only=command), words), outcome(build_parser(), words)
        assert alone == whole, words
    assert build_parser(only=command)._subparsers._group_actions[0].choices.keys() == {command}


def _shipped_ssv():
    from pathlib import Path

    return sorted((Path(__file__).resolve().parent.parent / "ssp" / "parameters").glob("*.ssv"))


@pytest.mark.parametrize("ssv", _shipped_ssv(), ids=lambda p: p.name)
def test_every_shipped_parameter_set_is_a_scenario_as_the_readme_says(ssv):
    """ssp/parameters/SET.INSTANCE.ssv (bare names, SSP's convention) is the scenario SET's values for INSTANCE."""
    from carcosim.scenarios import BUILTIN, get_scenario

    set_name, instance = ssv.stem.rsplit(".", 1)
    sc = get_scenario(ssv)
    assert sc.values()[instance] == BUILTIN[set_name].values()[instance]


def test_a_shipped_parameter_set_runs_through_carcosim_run(built, tmp_path):
    ssv = next(p for p in _shipped_ssv() if p.name == "paper-vc.controller.ssv")
    proc = _cli("run", ssv, "--ssp", built["ssp"], "--stop", "0.2", "--out", tmp_path / "o", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    bare = tmp_path / "loose.ssv"
    bare.write_text(ssv.read_text())
    proc = _cli("run", bare, "--ssp", built["ssp"], "--stop", "0.2", "--out", tmp_path / "o2", cwd=tmp_path)
    assert proc.returncode == 2 and "SET.INSTANCE.ssv" in proc.stderr, proc.stderr


END_PROCESS = '''
import atexit, ctypes, pathlib, sys, threading, time
from carcosim import cli

mode, mark = sys.argv[1], pathlib.Path(sys.argv[2])

def command(argv):
    atexit.register(mark.write_text, "atexit ran")
    if mode == "thread":  # a thread still working when the command returns: the interpreter's exit waits for it
        threading.Thread(target=lambda: (time.sleep(0.3), print("thread done", flush=True))).start()
    ctypes.CDLL(None).printf(b"from C\\n")  # stdout is a pipe: the line waits in the C library's buffer
    print("from Python")  # and this one in Python's
    return 3

cli._main = command
sys.exit(cli.main())
'''


@pytest.mark.parametrize("mode", ["plain", "thread"])
def test_the_command_line_ends_its_process_with_every_output_written(tmp_path, mode):
    """cli.main ends the process without the interpreter's teardown: its atexit handlers have run, Python's and C's
    buffered output reaches the pipe, the status is the command's; a thread still running is waited for."""
    (tmp_path / "end.py").write_text(END_PROCESS)
    mark = tmp_path / "mark"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # (which unbuffers C's stdout too)
    proc = subprocess.run([sys.executable, str(tmp_path / "end.py"), mode, str(mark)], capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 3, proc.stderr
    assert sorted(proc.stdout.splitlines()) == sorted(["from C", "from Python"] + ["thread done"] * (mode == "thread"))
    assert mark.read_text() == "atexit ran" and proc.stderr == ""


def test_output_to_a_pipe_the_reader_closed_ends_with_status_141_and_no_message(tmp_path):
    """'carcosim ... | head' whose reader left: the shell's status for it, 141, and not a word on stderr."""
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run(CLI + ["reference", "nominal", "--stop", "0.05", "--out", str(tmp_path / "r")],
                              stdout=write, stderr=subprocess.PIPE, text=True, timeout=120, cwd=tmp_path)
    finally:
        os.close(write)
    assert proc.returncode == 141 and proc.stderr == ""


def test_a_profiled_command_line_still_writes_its_profile(tmp_path):
    # cProfile runs on sys.setprofile before Python 3.12 and on sys.monitoring from 3.12 on
    prof = tmp_path / "run.prof"
    proc = subprocess.run([sys.executable, "-m", "cProfile", "-o", str(prof), "-m", "carcosim.cli", "check",
                           str(tmp_path / "nowhere")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert "no such folder" in proc.stderr  # the status is cProfile's: it swallows SystemExit (profile._Utils)
    import pstats

    functions = {f"{func[0]}:{func[2]}" for func in pstats.Stats(str(prof)).stats}  # type: ignore[attr-defined]
    assert any(f.endswith("cli.py:_main") for f in functions), sorted(functions)[:20]


# coverage's tracer: C settrace, or sys.monitoring (3.12 and later)
CORES = ["ctrace"] + (["sysmon"] if sys.version_info >= (3, 12) else [])


@pytest.mark.parametrize("core", CORES)
def test_a_command_line_under_coverage_still_writes_its_data(tmp_path, core):
    env = dict(os.environ, COVERAGE_CORE=core, COVERAGE_FILE=str(tmp_path / ".coverage"))
    proc = subprocess.run([sys.executable, "-m", "coverage", "run", "--source=carcosim", "-m", "carcosim.cli",
                           "check", str(tmp_path / "nowhere")], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path, env=env)
    assert "no such folder" in proc.stderr and proc.returncode == 2
    import coverage

    data = coverage.CoverageData(str(tmp_path / ".coverage"))
    data.read()
    cli = [f for f in data.measured_files() if f.endswith(os.path.join("carcosim", "cli.py"))]
    assert cli and len(data.lines(cli[0]) or ()) > 50, sorted(data.measured_files())[:10]


def test_a_command_line_under_importtime_reports_its_imports(tmp_path):
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "carcosim.cli", "check",
                           str(tmp_path / "nowhere")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert "no such folder" in proc.stderr and proc.returncode == 2
    timed = [line.rsplit("|", 1)[-1].strip() for line in proc.stderr.splitlines() if line.startswith("import time:")]
    assert "carcosim" in timed and "carcosim.interrupts" in timed, timed[-10:]  # carcosim.cli runs as __main__


def test_a_command_line_under_python_i_leaves_its_prompt(tmp_path):
    proc = subprocess.run([sys.executable, "-i", "-m", "carcosim.cli", "check", str(tmp_path / "nowhere")],
                          input="print('prompt', 6 * 7)\n", capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert "no such folder" in proc.stderr and "prompt 42" in proc.stdout


KEEPS_FREED = """
import resource, sys
import numpy as np
from carcosim import cli
status = cli.main(["run", "paper-ismc", "--ssp", sys.argv[1], "--out", sys.argv[2], "--stop", "0.1", "--quiet"])
a = np.ones(20001 * 21); del a
f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    a = np.ones(20001 * 21); del a
print(status, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


def test_a_run_keeps_the_memory_its_blocks_free(built, tmp_path):
    # carcosim._malloc's setting, as a sweep's workers make it (test_sweep): after 'carcosim run', a block freed and
    # allocated again comes from the heap, where a fresh mapping would fault its 821 pages in each time
    proc = subprocess.run([sys.executable, "-c", KEEPS_FREED, str(built["native"]["ssp"]), str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300)
    status, faults = proc.stdout.splitlines()[-1].split()
    assert status == "0" and int(faults) < 100, proc.stdout + proc.stderr
