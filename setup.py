"""The one thing pyproject.toml cannot declare: the optional C step kernel of the master (src/carcosim/_steploop.c).

Without a C compiler the build goes on without it and the master runs its step loop in Python (same results).
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension("carcosim._steploop", ["src/carcosim/_steploop.c"], optional=True)])
