"""A process that runs co-simulation after co-simulation, or block after block of one, keeps the memory it frees
(glibc's ``mallopt``).

A run allocates its rows (paper-ismc: 20 001 x 21 doubles, 3.4 MB), the reference's as many, and numpy temporaries
of a column each (160 kB). Above glibc's mmap threshold each of them is a mapping of its own, returned to the
system when freed, whose pages fault in again at the next run: about 1 200 page faults a run, measured, and 15 to
25 % of a native sweep run's time on the 2-core VM of benchmarks/results.md. A sweep's workers (and the CLI
commands that co-simulate in their own process: a run's formatters also take a 1 MB buffer a block) raise the mmap
threshold to glibc's largest and the trim threshold above it, so freed blocks are taken again from the heap. A
worker keeps at most :data:`TRIM_THRESHOLD` bytes of freed memory that way.

Not glibc (macOS, Windows, musl's no-op): nothing changes, and :func:`keep_freed_memory` says so.
"""

from __future__ import annotations

__all__ = ["keep_freed_memory", "MMAP_THRESHOLD", "TRIM_THRESHOLD"]

_M_TRIM_THRESHOLD = -1  # glibc's malloc.h
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20  # glibc's largest (HEAP_MAX_SIZE / 2 on 64-bit): blocks up to it come from the heap
TRIM_THRESHOLD = 128 << 20  # freed memory at the top of the heap kept, up to this


def keep_freed_memory() -> bool:
    """Set this process's malloc so that blocks up to :data:`MMAP_THRESHOLD` freed by one run serve the next one.

    Returns
    -------
    bool
        Whether the C library took both settings (False where it has no ``mallopt``).
    """
    import ctypes  # lazy: only the processes that run many co-simulations need it

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, TypeError, AttributeError):  # no symbols of the process (Windows), no mallopt (macOS)
        return False
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
