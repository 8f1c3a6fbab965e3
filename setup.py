"""What pyproject.toml cannot declare:

- the optional C step kernel of the master (src/carcosim/cosim/_steploop.c). Without a C compiler the build goes
  on without it and the master runs its step loop in Python (same results). The kernel carries the SHA-256 of the
  source it was built from, so carcosim can tell a stale build (an editable install whose _steploop.c changed
  since) and not use it, and the ABI number of the structures it shares with cosim/kernel.py, which is written
  there once and passed in here;
- the FMUs' sources (fmu_src/: the slaves, their readmes, the C runtime, the native FMUs' C) copied into the package as
  carcosim/fmu_src, so that an installed carcosim (a wheel, not a checkout) can build the FMUs.
"""

import hashlib
import re
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).parent
SOURCE = "src/carcosim/cosim/_steploop.c"
DIGEST = hashlib.sha256((HERE / SOURCE).read_bytes()).hexdigest()
ABI = re.search(r"^ABI = (\d+)", (HERE / "src/carcosim/cosim/kernel.py").read_text(), re.M).group(1)
FMU_SOURCES = ("*.py", "*.c", "*.h", "*.md")


class BuildPyWithFmuSources(build_py):
    """build_py, plus fmu_src/ (sources only) as carcosim/fmu_src in the built package."""

    def run(self):
        super().run()
        target = Path(self.build_lib) / "carcosim" / "fmu_src"
        if target.exists():
            shutil.rmtree(target)
        for pattern in FMU_SOURCES:
            for f in sorted((HERE / "fmu_src").rglob(pattern)):
                dest = target / f.relative_to(HERE / "fmu_src")
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(f, dest)


setup(cmdclass={"build_py": BuildPyWithFmuSources},
      ext_modules=[Extension("carcosim.cosim._steploop", [SOURCE], optional=True,
                             include_dirs=["fmu_src/fmi2_headers"],
                             define_macros=[("CARCOSIM_KERNEL_SOURCE", f'"{DIGEST}"'),
                                            ("CARCOSIM_KERNEL_ABI", ABI)])])
