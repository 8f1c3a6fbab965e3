"""Doubles to test a writer of Python's float repr on (cosim/_rowformat.cpp, the native FMUs' cc_repr)."""

import math

import numpy as np


def doubles(n: int, seed: int) -> np.ndarray:
    """Edge cases, then random bit patterns (every exponent, subnormals, NaNs and infinities among them), then the
    kinds of values a run writes (short decimals, moderate magnitudes, integers, neighbours of powers of 10)."""
    rng = np.random.default_rng(seed)
    edges = [0.0, -0.0, 1.0, -1.0, 2.0, 20.0, 0.1, 0.2, 0.3, 1 / 3, 2 / 3, 1e-5, 1e-4, 9.999999999999999e-05,
             1e15, 1e16, 9999999999999998.0, 1.5e16, 123456789012345678.0, 5e-324, 1e-323, 2.2250738585072014e-308,
             2.225073858507201e-308, 1.7976931348623157e308, math.inf, -math.inf, math.nan, -math.nan,
             1.5310000000000001, 0.001, 2.0**-1074 * 3, 2.0**52, 2.0**53, 2.0**53 + 2, 2.0**63, 2.0**64, 1e21, 1e22,
             1e23, 5e-310, math.pi, math.e, 0.17453292519943295, 299792458.0, 1e100, 1e-100, 1e308, 1e-307]
    edges += [math.ldexp(1.0, e) for e in range(-1074, 1024)]
    pow10 = [10.0**k for k in range(-323, 309)]
    edges += pow10 + [math.nextafter(p, math.inf) for p in pow10] + [math.nextafter(p, 0.0) for p in pow10]
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64).view(np.float64)
    typical = np.concatenate([
        rng.uniform(-10, 10, n // 4), rng.uniform(-1e-3, 1e-3, n // 8),
        *(np.round(rng.uniform(-1e4, 1e4, n // 64), d) for d in range(8)),
        rng.integers(-10**15, 10**15, n // 16).astype(np.float64),
        rng.standard_normal(n // 8) * 10.0 ** rng.integers(-30, 30, n // 8),
    ])
    return np.concatenate([np.array(edges), bits, typical])
