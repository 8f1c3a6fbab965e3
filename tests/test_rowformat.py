"""results.csv rows formatted in C++ (cosim/_rowformat.cpp: std::to_chars and the layout of
fmu_src/native/repr_layout.h): the bytes of Python's repr, on millions of doubles."""

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from carcosim.cosim import kernel
from carcosim.cosim.observers import format_rows
from carcosim.fmu.specs import find_fmu_src
from doubles import doubles as _doubles

SRC = Path(kernel.__file__).parent


def _expected(values: np.ndarray, cols: int) -> bytes:
    rows = values.reshape(-1, cols).tolist()
    return "".join(",".join(map(repr, r)) + "\n" for r in rows).encode("ascii")


def test_the_kernel_writes_the_bytes_of_python_repr():
    """2 million doubles through the installed kernel, 7 per row, against repr."""
    k = kernel.load()
    assert k is not None, "carcosim._steploop was not built: pip install needs a C compiler"
    values = _doubles(2_000_000, seed=1)
    values = values[: len(values) // 7 * 7]
    got = bytes(k.format_rows(values.reshape(-1, 7)))
    want = _expected(values, 7)
    if got != want:  # name the first value that differs
        for g, w, x in zip(got.decode().replace("\n", ",").split(","), want.decode().replace("\n", ",").split(","),
                           values.tolist(), strict=False):
            assert g == w, f"{x!r}: C wrote {g!r}"
    assert got == want


@pytest.fixture(scope="module")
def standalone(tmp_path_factory):
    """_rowformat.cpp compiled on its own, with warnings as errors."""
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    lib = tmp_path_factory.mktemp("rowformat") / "librowformat.so"
    cmd = [cxx, "-O2", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-shared", "-fPIC",
           f"-I{find_fmu_src() / 'native'}", str(SRC / "_rowformat.cpp"), "-o", str(lib)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    fn = ctypes.CDLL(str(lib)).carcosim_format_rows
    fn.restype = ctypes.c_int64
    fn.argtypes = (ctypes.c_void_p, ctypes.c_int64, ctypes.c_int64, ctypes.c_void_p, ctypes.c_int64)
    return fn


def _call(fn, block: np.ndarray, capacity: int | None = None) -> bytes | int:
    block = np.ascontiguousarray(block, dtype=np.float64)
    rows, cols = block.shape
    cap = rows * cols * 25 if capacity is None else capacity
    out = ctypes.create_string_buffer(max(cap, 1))
    n = fn(block.ctypes.data, rows, cols, out, cap)
    return n if n < 0 else out.raw[:n]


def test_the_standalone_build_writes_the_bytes_of_python_repr(standalone):
    values = _doubles(600_000, seed=2)
    values = values[: len(values) // 3 * 3]
    assert _call(standalone, values.reshape(-1, 3)) == _expected(values, 3)


def test_a_buffer_too_small_is_refused_untouched(standalone):
    fn = standalone
    block = np.full((4, 3), -2.2250738585072014e-308)  # 24 characters each, the longest repr
    assert _call(fn, block) == _expected(block.ravel(), 3)
    assert _call(fn, block, capacity=4 * 3 * 25 - 1) == -1
    assert _call(fn, np.zeros((0, 3))) == b""


def test_the_kernel_refuses_what_it_cannot_read_as_rows_of_doubles():
    k = kernel.load()
    for bad in (np.zeros(6), np.zeros((3, 2), dtype=np.float32), np.zeros((2, 6))[:, ::2], np.zeros((3, 2), ">f8")):
        with pytest.raises(ValueError, match="C-contiguous 2-d float64"):
            k.format_rows(bad)
    assert bytes(k.format_rows(np.zeros((0, 4)))) == b""


def test_the_writer_gives_the_same_bytes_with_and_without_the_kernel(monkeypatch):
    block = _doubles(30_000, seed=4)[:21 * 1000].reshape(-1, 21)
    with_kernel = bytes(format_rows(block))
    monkeypatch.setattr(kernel, "_KERNEL", [None, "disabled by the test"])
    assert bytes(format_rows(block)) == with_kernel == _expected(block.ravel(), 21)


@pytest.mark.parametrize("cols", [2, 21, 300])
def test_columns_that_repeat_an_earlier_one_in_some_rows_are_written_as_repr(standalone, cols):
    """The formatter copies the text of an earlier column that holds the same bits (a connected output and input):
    every mix of rows where a column repeats another, repeats a different one, or differs, in front of and beyond
    the columns it tracks (256), with zeros of both signs and NaNs of other bits; the first row all zeros."""
    rng = np.random.default_rng(cols)
    rows = 1500
    values = _doubles(2 * rows * cols, seed=5)[: rows * cols].reshape(rows, cols)
    values[rng.random(values.shape) < 0.05] = 0.0
    values[rng.random(values.shape) < 0.05] = -0.0
    values.view(np.uint64)[rng.random(values.shape) < 0.02] = 0x7FF8_0000_0000_0001  # a NaN, not float('nan')
    for c in range(1, cols):
        twin = rng.integers(0, c)
        repeats = rng.random(rows) < rng.choice([0.0, 0.5, 0.99, 1.0])
        values[repeats, c] = values[repeats, twin]
    values[0] = 0.0
    block = np.ascontiguousarray(values)
    want = _expected(block.ravel(), cols)
    assert _call(standalone, block) == want
    assert bytes(kernel.load().format_rows(block)) == want
