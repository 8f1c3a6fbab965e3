/* results.csv rows in C++: each double as Python's repr writes it, joined by commas, one line per row.
 *
 * The Python writer (io/results.py) calls repr itself, about 0.5 µs a value. Here C++17's std::to_chars (libstdc++'s,
 * GCC 11 or later) gives the shortest round-trip digits (of those, the closest to x, as repr's), and the layout shared
 * with the native FMUs (fmu_src/native/repr_layout.h) writes them as repr does. tests/test_rowformat.py proves the
 * bytes against repr on millions of doubles. No allocation, no locale, no Python API: the kernel calls this through
 * ctypes with the Python lock released.
 *
 * Until 2026-12 this file was a hand-written Ryu (258 lines and a 686-line table of powers of 5). Measured side by side
 * (2026-12-17, Xeon 2.0 GHz, 21 columns of values like a run's): 233 ns a value here against 185 ns for that Ryu
 * (1.25x), with repr about 1300 ns. The maintained library serves, so the hand-written code went.
 */
#include <charconv>
#include <cmath>
#include <cstdint>

#include "repr_layout.h"

/* Write rows x cols doubles (row-major) as CSV lines into out; returns the bytes written, or -1 if capacity is
 * below rows * (cols * (CC_REPR_MAX_CHARS + 1)) and nothing was written. */
extern "C" int64_t carcosim_format_rows(const double *block, int64_t rows, int64_t cols, char *out, int64_t capacity) {
    if (rows < 0 || cols < 1 || capacity / (CC_REPR_MAX_CHARS + 1) / cols < rows)
        return -1;
    char *o = out;
    char sci[32];
    for (int64_t r = 0; r < rows; r++) {
        const double *row = block + r * cols;
        for (int64_t c = 0; c < cols; c++) {
            const double x = row[c];
            if (std::isfinite(x)) /* at most 24 characters: the result always fits */
                *std::to_chars(sci, sci + sizeof sci - 1, x, std::chars_format::scientific).ptr = '\0';
            o = cc_repr_layout(o, x, sci);
            *o++ = c + 1 < cols ? ',' : '\n';
        }
    }
    return (int64_t)(o - out);
}

extern "C" int64_t carcosim_format_max_chars(void) { return CC_REPR_MAX_CHARS + 1; }
