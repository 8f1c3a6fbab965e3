"""Each private internal of a dependency that carcosim._private reaches still exists in the installed versions: a
dependency that renames one fails here, by name."""

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

import pytest

from carcosim._private import blake2b, kill_pool_workers, release_scheduler_workdir


def test_a_process_pool_still_keeps_its_workers_where_carcosim_kills_them():
    pool = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"))
    try:
        assert pool.submit(int, "7").result(timeout=120) == 7
        procs = list(pool._processes.values()) if not hasattr(pool, "kill_workers") else []
        assert hasattr(pool, "kill_workers") or procs, "ProcessPoolExecutor has neither kill_workers nor _processes"
        kill_pool_workers(pool)
        for proc in procs:
            # The pool's own thread reaps a worker that died, and may do so while join() waits on it: join() then
            # returns before the exit code is stored (CPython's Popen.poll gets ECHILD), so wait for it to appear.
            deadline = time.monotonic() + 30
            while proc.exitcode is None and time.monotonic() < deadline:
                proc.join(timeout=0.1)
            assert proc.exitcode is not None and proc.exitcode < 0  # killed
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


@pytest.mark.slow
def test_a_dask_scheduler_still_keeps_its_workdir_where_carcosim_releases_it(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                                  local_directory=str(tmp_path / "workers"),
                                  scheduler_kwargs={"local_directory": str(tmp_path / "scheduler")}) as cluster:
        workdir = cluster.scheduler._workdir
        assert hasattr(workdir, "release"), "distributed's scheduler has no _workdir.release()"
    release_scheduler_workdir(cluster)


PROXY = """
import ctypes
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from carcosim._private import format_fmi2_messages

seen = []
callbacks = fmi2CallbackFunctions()
keep = fmi2CallbackLoggerTYPE(lambda env, name, status, category, message: seen.append(message))
callbacks.logger = keep
assert format_fmi2_messages(callbacks), "fmpy.logging.addLoggerProxy is gone"
assert ctypes.cast(callbacks.logger, ctypes.c_void_p).value != ctypes.cast(keep, ctypes.c_void_p).value
callbacks.logger(None, b"x", 0, b"logAll", b"%s and %d", b"formatted", ctypes.c_int(7))
assert seen == [b"formatted and 7"], seen
"""


def test_fmpy_still_ships_the_logger_proxy_carcosim_formats_messages_with():
    # in a process of its own: the proxy forwards every FMU's messages of the process to the one function given
    # last, and this one is not carcosim's (it would take the messages of the tests that run after it)
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", PROXY], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


EXIT_HANDLERS = """
import atexit, os
from carcosim._private import run_exit_handlers

ran = []
atexit.register(ran.append, "first registered")
atexit.register(ran.append, "last registered")
run_exit_handlers()
assert ran == ["last registered", "first registered"], ran
run_exit_handlers()  # they ran once: unregistered
assert len(ran) == 2, ran
print("ok", flush=True)
os._exit(0)
"""


def test_atexit_still_runs_its_handlers_on_request_where_the_command_line_ends_its_process():
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", EXIT_HANDLERS], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout == "ok\n", proc.stderr


def test_cpython_still_has_the_built_in_blake2_that_carcosim_hashes_with_and_it_is_hashlibs():
    import hashlib
    import subprocess
    import sys

    import _blake2  # the module carcosim._private.blake2b takes it from: its ImportError fallback is not the case

    data = bytes(range(256)) * 1000
    assert _blake2.blake2b is hashlib.blake2b  # hashlib's blake2b is this one, nothing else
    assert blake2b(data).hexdigest() == hashlib.blake2b(data, digest_size=32).hexdigest()
    h = blake2b()
    h.update(data[:1000])
    h.update(data[1000:])
    assert h.hexdigest() == blake2b(data).hexdigest() and len(h.hexdigest()) == 64
    # and the point of it: a run's process never imports hashlib (OpenSSL)
    code = ("import sys; from carcosim._private import blake2b; blake2b(b'x').hexdigest(); "
            "assert 'hashlib' not in sys.modules and '_hashlib' not in sys.modules, 'hashlib imported'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_fmpy_still_ships_the_fmi_schemas_carcosim_checks_model_descriptions_with(built, tmp_path):
    import zipfile

    import fmpy
    from lxml import etree

    from carcosim._private import fmi_schema

    for version in ("1.0", "2.0", "3.0"):
        assert fmi_schema(version) is not None and fmi_schema(version) is fmi_schema(version)  # parsed once
    assert fmi_schema("9.0") is None
    good = zipfile.ZipFile(built["CarPlant"]).read("modelDescription.xml")
    bad = good.replace(b'fmiVersion="2.0"', b'fmiVersion="2.0" notAnAttribute="1"')
    for xml, valid in ((good, True), (bad, False)):
        path = tmp_path / "modelDescription.xml"
        path.write_bytes(xml)
        assert fmi_schema("2.0").validate(etree.parse(str(path))) is valid
        try:  # fmpy's own check says the same
            fmpy.read_model_description(str(path), validate=True)
            fmpy_valid = True
        except Exception:  # noqa: BLE001 - fmpy's ValidationError
            fmpy_valid = False
        assert fmpy_valid is valid


def test_fmpy_still_ships_the_ssp_schemas_carcosim_validates_an_ssp_with(built, tmp_path):
    # carcosim's validation of an .ssd and an .ssv against fmpy's copies of the SSP 1.0 schemas, parsed once,
    # gives the verdict of fmpy's read_ssd(validate=True) on the same files
    import zipfile

    from fmpy.ssp.ssd import read_ssd
    from lxml import etree

    from carcosim._private import SSP_SCHEMAS, ssp_schema

    for name in SSP_SCHEMAS:
        assert ssp_schema(name) is ssp_schema(name)
    with pytest.raises(ValueError):
        ssp_schema("../elsewhere.xsd")
    with zipfile.ZipFile(built["ssp"]) as z:
        members = {i.filename: z.read(i) for i in z.infolist()}
    ssd, ssv = members["SystemStructure.ssd"], members["resources/paper-ismc.plant.ssv"]
    cases = [("SystemStructure.ssd", ssd, True),
             ("SystemStructure.ssd", ssd.replace(b"<ssd:Elements>", b"<ssd:Elements><ssd:Nope/>"), False),
             ("resources/paper-ismc.plant.ssv", ssv, True),
             ("resources/paper-ismc.plant.ssv", ssv.replace(b"<ssv:Parameters>", b"<ssv:Parameters><ssv:Nope/>"),
              False)]
    for member, data, valid in cases:
        schema = ssp_schema("SystemStructureDescription.xsd" if member.endswith(".ssd")
                            else "SystemStructureParameterValues.xsd")
        assert schema.validate(etree.fromstring(data)) is valid, member
        archive = tmp_path / f"case{len(list(tmp_path.iterdir()))}.ssp"
        with zipfile.ZipFile(archive, "w") as z:
            for name, body in members.items():
                z.writestr(name, data if name == member else body)
        try:
            read_ssd(str(archive), validate=True)
            fmpy_valid = True
        except Exception:  # noqa: BLE001 - fmpy raises plain exceptions
            fmpy_valid = False
        assert fmpy_valid is valid, member


def test_fmpy_still_reads_a_model_description_from_a_zip_in_memory(built):
    # fmpy_model_view: fmpy's read_model_description and validate_fmu take a file object as a zip holding the
    # model description, and read it as they read the FMU
    import zipfile

    import fmpy
    from fmpy.validation import validate_fmu

    from carcosim._private import fmpy_model_view

    for fmu in (built["CarPlant"], built["native"]["CarPlant"], built["native"]["fmi3"]["CarPlant"]):
        data = zipfile.ZipFile(fmu).read("modelDescription.xml")
        seen, own = fmpy.read_model_description(fmpy_model_view(data)), fmpy.read_model_description(str(fmu))
        assert (seen.guid, seen.fmiVersion, [(v.name, v.valueReference, v.causality) for v in seen.modelVariables]) \
            == (own.guid, own.fmiVersion, [(v.name, v.valueReference, v.causality) for v in own.modelVariables])
        assert validate_fmu(fmpy_model_view(data)) == [] == validate_fmu(str(fmu))


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_still_types_its_fmi_functions_in_loadfunctions_as_carcosims_table_replays(built, unzipped, version):
    # each wrapper made by fmpy's own class against the second one made by carcosim's subclass (whose table was
    # read off the methods once): the same FMI functions with the same types, in fmpy's _functions
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    from carcosim import _private
    from carcosim._private import fmpy_wrapper_class

    base = FMU2Slave if version == 2 else FMU3Slave
    fmu = built["native"]["CarPlant"] if version == 2 else built["native"]["fmi3"]["CarPlant"]
    md = fmpy.read_model_description(str(fmu))
    folder = unzipped(fmu)
    make = dict(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier)
    cls = fmpy_wrapper_class(base)
    assert cls is fmpy_wrapper_class(base) and issubclass(cls, base) and cls.__name__ == base.__name__
    fmpy_own = base(instanceName="a", **make)
    cls(instanceName="b", **make)
    replayed = cls(instanceName="c", **make)

    def table(w):
        return {name: (f.__name__, list(f.argnames), list(f.argtypes), f.restype) for name, f in w._functions.items()}

    assert table(replayed) == table(fmpy_own) and len(table(fmpy_own)) > 20
    # and the table is carcosim's reading of the methods, not fmpy's derivation run as a fallback
    read = _private._fmi_table(base, f"fmi{version}")
    assert read is not None and {name: (c, a, t, r) for name, c, a, t, r in read} == table(fmpy_own)
    for w in (fmpy_own, replayed):  # usable: instantiate and free through fmpy's own methods
        w.instantiate()
        w.freeInstance()
