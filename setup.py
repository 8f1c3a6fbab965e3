"""The one thing pyproject.toml cannot declare: the optional C step kernel of the master (src/carcosim/cosim/_steploop.c).

Without a C compiler the build goes on without it and the master runs its step loop in Python (same results).
The kernel carries the SHA-256 of the source it was built from, so carcosim can tell a stale build (an editable
install whose _steploop.c changed since) and not use it.
"""

import hashlib
from pathlib import Path

from setuptools import Extension, setup

SOURCE = "src/carcosim/cosim/_steploop.c"
DIGEST = hashlib.sha256((Path(__file__).parent / SOURCE).read_bytes()).hexdigest()

setup(ext_modules=[Extension("carcosim.cosim._steploop", [SOURCE], optional=True,
                             define_macros=[("CARCOSIM_KERNEL_SOURCE", f'"{DIGEST}"')])])
