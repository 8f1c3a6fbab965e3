"""Dask's preload for the workers of the LocalCluster a sweep starts (``carcosim sweep --dask-local``).

As for carcosim's own local workers, a Ctrl-C is the parent's to handle (it cancels the runs and closes the
cluster): the workers start with SIGINT and SIGTERM blocked (:class:`~carcosim.interrupts.starting_children`),
and here (:func:`~carcosim.interrupts.set_up_child`), before the worker connects, SIGINT is ignored and both are
unblocked. A Ctrl-C in the terminal, which reaches the whole process group, then no longer makes a starting worker
print a traceback. The worker's temporary files (the FMUs it extracts) go to its own folder inside the cluster's
private scratch folder, which the sweep removes at the end, however the worker ends.
"""

from __future__ import annotations

import signal
import tempfile

from .._malloc import keep_freed_memory
from ..interrupts import set_up_child

__all__ = ["dask_setup"]


def dask_setup(worker) -> None:
    """Called by Dask in each worker process as it starts."""
    tempfile.tempdir = worker.local_directory
    set_up_child({signal.SIGINT: signal.SIG_IGN}, parent=None)  # Dask's nanny watches over its workers
    keep_freed_memory()  # run after run: freed rows are reused, not faulted in again
