"""Drive the two FMUs with plain fmpy (zero-delay loop: controller before plant) in a process where carcosim
cannot be imported, and where a decoy module named ``carcosim`` is loaded to try to fool the FMUs.

usage: python fmpy_loop.py CarPlant.fmu IsmcController.fmu OUT.csv N_STEPS

The FMUs are extracted into OUT.csv's folder.
"""

import importlib.abc
import sys
import types
from pathlib import Path


class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "carcosim" or name.startswith("carcosim."):
            raise ImportError(f"{name} is blocked in this process")
        return None


sys.meta_path.insert(0, _Block())
decoy = types.ModuleType("carcosim")
decoy.__path__ = []  # a package with nothing in it: any 'from carcosim.x import' fails
sys.modules["carcosim"] = decoy

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402


def load(path, name):
    md = read_model_description(path)
    unzipdir = extract(path, str(Path(sys.argv[3]).parent / name))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    fmu.instantiate()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


plant, pv = load(sys.argv[1], "plant")
ctrl, cv = load(sys.argv[2], "controller")
n_steps = int(sys.argv[4])
h = 1e-3
for f in (plant, ctrl):
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
q_out = [pv[n] for n in ("x", "y", "theta", "phi")]
q_in = [cv[n] for n in ("x", "y", "theta", "phi")]
u_out = [cv["u1"], cv["u2"]]
u_in = [pv["u1"], pv["u2"]]
ctrl.setReal(q_in, plant.getReal(q_out))
plant.setReal(u_in, ctrl.getReal(u_out))
for f in (plant, ctrl):
    f.exitInitializationMode()
with open(sys.argv[3], "w") as out:
    out.write("time,x,y\n")
    for n in range(n_steps + 1):
        t = 0.0 + n * h
        q = plant.getReal(q_out)
        ctrl.setReal(q_in, q)
        plant.setReal(u_in, ctrl.getReal(u_out))
        out.write(f"{t!r},{q[0]!r},{q[1]!r}\n")
        if n == n_steps:
            break
        ctrl.doStep(t, h)
        plant.doStep(t, h)
for f in (plant, ctrl):
    f.terminate()
    f.freeInstance()
assert not any(m == "carcosim" or m.startswith("carcosim.") for m in sys.modules if sys.modules[m] is not decoy)
print("ok")
