"""The one thing pyproject.toml cannot declare: the optional C step kernel of the master
(src/carcosim/cosim/_steploop.c).

Without a C compiler the build goes on without it and the master runs its step loop in Python (same results).
The kernel carries the SHA-256 of the source it was built from, so carcosim can tell a stale build (an editable
install whose _steploop.c changed since) and not use it, and the ABI number of the structures it shares with
cosim/kernel.py, which is written there once and passed in here.
"""

import hashlib
import re
from pathlib import Path

from setuptools import Extension, setup

HERE = Path(__file__).parent
SOURCE = "src/carcosim/cosim/_steploop.c"
DIGEST = hashlib.sha256((HERE / SOURCE).read_bytes()).hexdigest()
ABI = re.search(r"^ABI = (\d+)", (HERE / "src/carcosim/cosim/kernel.py").read_text(), re.M).group(1)

setup(ext_modules=[Extension("carcosim.cosim._steploop", [SOURCE], optional=True,
                             define_macros=[("CARCOSIM_KERNEL_SOURCE", f'"{DIGEST}"'), ("CARCOSIM_KERNEL_ABI", ABI)])])
