"""What pyproject.toml cannot declare:

- the optional C step kernel of the master (src/carcosim/cosim/_steploop.c; _rowformat.cpp, C++17, which
  writes the rows of results.csv with the layout it shares with the native FMUs, fmu_src/native/repr_layout.h;
  and _reference.c, the monolithic reference on the native FMUs' equations, fmu_src/native/carcosim_core.c).
  Without a C and C++ compiler (GCC 11 or later, for std::to_chars of a double) the build goes on without it and
  the master runs its step loop in Python and formats with repr (same results, same bytes). The kernel carries the
  BLAKE2b-256 of the sources it was built from (cosim/kernel.py's SOURCES then SHARED, in that order), so carcosim can
  tell a stale build (an editable install whose sources changed since) and not use it, and the ABI number of the
  structures it shares with cosim/kernel.py, which is written there once and passed in here;
- the FMUs' sources (fmu_src/: the slaves, their readmes, the C runtime, the native FMUs' C) copied into the package as
  carcosim/fmu_src, so that an installed carcosim (a wheel, not a checkout) can build the FMUs.
"""

import ast
import hashlib
import re
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext
from setuptools.command.build_py import build_py

HERE = Path(__file__).parent
KERNEL = HERE / "src/carcosim/cosim"
KERNEL_PY = (KERNEL / "kernel.py").read_text()
SOURCES = ast.literal_eval(re.search(r"^SOURCES = (\(.*?\))", KERNEL_PY, re.M | re.S).group(1))
SHARED = ast.literal_eval(re.search(r"^SHARED = (\(.*?\))", KERNEL_PY, re.M | re.S).group(1))
DIGEST = hashlib.blake2b(b"".join([(KERNEL / name).read_bytes() for name in SOURCES]
                                  + [(HERE / "fmu_src" / name).read_bytes() for name in SHARED]),
                         digest_size=32).hexdigest()  # as carcosim._private.blake2b
ABI = re.search(r"^ABI = (\d+)", KERNEL_PY, re.M).group(1)
FMU_SOURCES = ("*.py", "*.c", "*.h", "*.md", "*_in.csv", "*_ref.csv", "*_ref.opt")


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


class BuildExtExactFloats(build_ext):
    """build_ext, with floating-point contraction off where the compiler takes the flag (GCC, clang): the C
    reference (cosim/_reference.c on fmu_src/native/carcosim_core.c) must give the Python core's bits, and a fused
    multiply-add (aarch64's default) rounds once where Python rounds twice. The native FMUs compile so too."""

    def build_extensions(self):
        if self.compiler.compiler_type == "unix":
            for ext in self.extensions:
                ext.extra_compile_args = [*ext.extra_compile_args, "-ffp-contract=off"]
        super().build_extensions()


setup(cmdclass={"build_py": BuildPyWithFmuSources, "build_ext": BuildExtExactFloats},
      ext_modules=[Extension("carcosim.cosim._steploop",
                             [f"src/carcosim/cosim/{n}" for n in SOURCES]
                             + [f"fmu_src/{n}" for n in SHARED if n.endswith(".c")],
                             depends=[f"fmu_src/{n}" for n in SHARED if not n.endswith(".c")], optional=True,
                             language="c++",
                             include_dirs=["fmu_src/fmi2_headers", "fmu_src/fmi3_headers", "fmu_src/native",
                                           "fmu_src/contract"],
                             define_macros=[("CARCOSIM_KERNEL_SOURCE", f'"{DIGEST}"'),
                                            ("CARCOSIM_KERNEL_ABI", ABI)])])
