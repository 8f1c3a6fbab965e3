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
 *
 * A value that repeats an earlier column of its row is copied, not formatted again (see twin below): paper-ismc's rows
 * hold 7 such values in 21 (the controller's inputs are the plant's outputs). Measured side by side on those rows
 * (2026-12-17, same machine): 221 ns a value without the copies, 168 ns with them.
 */
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "repr_layout.h"

/* Connected variables are recorded twice in a row (an output and the input it drives: the same double), so each
 * column remembers a twin: an earlier column of the row that held the same bits. Where the twin holds them again, its
 * text is copied instead of formatted again (the same bits have the same repr). The twins are looked for among the
 * first MAX_TWINS columns in a block's rows 0, 1, 2, 4, 8, ... (a first row of zeros pairs columns that are equal
 * only there); a twin that differs in a row is simply not used for that row. */
static const int64_t MAX_TWINS = 256;

/* Write rows x cols doubles (row-major) as CSV lines into out; returns the bytes written, or -1 if capacity is
 * below rows * (cols * (CC_REPR_MAX_CHARS + 1)) and nothing was written. */
extern "C" int64_t carcosim_format_rows(const double *block, int64_t rows, int64_t cols, char *out, int64_t capacity) {
    if (rows < 0 || cols < 1 || capacity / (CC_REPR_MAX_CHARS + 1) / cols < rows)
        return -1;
    char *o = out;
    char sci[32];
    const int64_t tracked = cols < MAX_TWINS ? cols : MAX_TWINS;
    int16_t twin[MAX_TWINS];   /* column -> an earlier column that held the same bits, or -1 */
    int32_t start[MAX_TWINS];  /* column -> where its text starts in the current row (from the row's start) */
    uint8_t length[MAX_TWINS]; /* and its length */
    for (int64_t r = 0; r < rows; r++) {
        const double *row = block + r * cols;
        char *const line = o;
        if ((r & (r - 1)) == 0) /* r = 0 or a power of 2 */
            for (int64_t c = 0; c < tracked; c++) {
                twin[c] = -1;
                for (int64_t j = 0; j < c; j++)
                    if (std::memcmp(&row[c], &row[j], sizeof(double)) == 0) {
                        twin[c] = (int16_t)j;
                        break;
                    }
            }
        for (int64_t c = 0; c < cols; c++) {
            const double x = row[c];
            char *const at = o;
            const int64_t j = c < tracked ? twin[c] : -1;
            if (j >= 0 && std::memcmp(&row[j], &x, sizeof(double)) == 0) {
                std::memcpy(o, line + start[j], length[j]);
                o += length[j];
            } else {
                if (std::isfinite(x)) /* at most 24 characters: the result always fits */
                    *std::to_chars(sci, sci + sizeof sci - 1, x, std::chars_format::scientific).ptr = '\0';
                o = cc_repr_layout(o, x, sci);
            }
            if (c < tracked) {
                start[c] = (int32_t)(at - line);
                length[c] = (uint8_t)(o - at);
            }
            *o++ = c + 1 < cols ? ',' : '\n';
        }
    }
    return (int64_t)(o - out);
}

extern "C" int64_t carcosim_format_max_chars(void) { return CC_REPR_MAX_CHARS + 1; }
