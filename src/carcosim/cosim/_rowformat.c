/* results.csv rows in C: each double as Python's repr writes it, joined by commas, one line per row.
 *
 * repr(x) is the shortest decimal string that reads back as x (of those, the closest to x), laid out as CPython's
 * float.__repr__ lays it out: positional for 1e-4 <= |x| < 1e16 ("0.0001", "1234.5", "2.0"), else with an exponent
 * of at least two digits ("1e-05", "1.5e+16"); "-0.0", "nan", "inf", "-inf". The Python writer
 * (io/results.py) calls repr itself, about 0.5 µs a value; this file gives the same bytes in a tenth of that, and
 * tests/test_rowformat.py proves it on millions of doubles against repr.
 *
 * The shortest digits come from Ulf Adams' Ryu algorithm ("Ryu: fast float-to-string conversion", PLDI 2018): the
 * interval of decimals that round to x is scaled by a 125-bit power of 5 (the tables of _rowformat_tables.h), and
 * digits are removed while the interval's ends still differ. Written for carcosim after the paper and its
 * reference implementation; no allocation, no locale, no Python API (the kernel calls it through ctypes with the
 * Python lock released).
 */
#include <stdint.h>
#include <string.h>

#include "_rowformat_tables.h"

#define MANTISSA_BITS 52
#define EXPONENT_BIAS 1023

/* floor(log10(2^e)) and floor(log10(5^e)), and the bit length of 5^e, for the exponents a double has */
static inline uint32_t log10_pow2(int32_t e) { return ((uint32_t)e * 78913u) >> 18; }
static inline uint32_t log10_pow5(int32_t e) { return ((uint32_t)e * 732923u) >> 20; }
static inline int32_t pow5_bits(int32_t e) { return (int32_t)((((uint32_t)e * 1217359u) >> 19) + 1); }

/* value is divisible by 5^p (value != 0): multiply by the inverse of 5 modulo 2^64 while the result stays a multiple */
static inline int multiple_of_pow5(uint64_t value, uint32_t p) {
    uint32_t count = 0;
    for (;;) {
        value *= 14757395258967641293u; /* 5 * this = 1 (mod 2^64) */
        if (value > 3689348814741910323u) /* floor(2^64 / 5): beyond it, value was no multiple of 5 */
            break;
        ++count;
    }
    return count >= p;
}

static inline int multiple_of_pow2(uint64_t value, uint32_t p) { return (value & ((1ull << p) - 1)) == 0; }

/* (m * mul) >> j, where mul is a 128-bit table entry {low, high}, m < 2^55 and j - 64 lies in [49, 58] */
static inline uint64_t mul_shift(uint64_t m, const uint64_t mul[2], int32_t j) {
#if defined(__SIZEOF_INT128__) && !defined(ROWFORMAT_NO_INT128)
    const unsigned __int128 b0 = (unsigned __int128)m * mul[0];
    const unsigned __int128 b2 = (unsigned __int128)m * mul[1];
    return (uint64_t)(((b0 >> 64) + b2) >> (j - 64));
#else /* the same product from 32-bit halves */
    const uint64_t m_lo = (uint32_t)m, m_hi = m >> 32;
    uint64_t hi0, lo1, hi1;
    {
        const uint64_t b_lo = (uint32_t)mul[0], b_hi = mul[0] >> 32;
        const uint64_t ll = m_lo * b_lo, lh = m_lo * b_hi, hl = m_hi * b_lo, hh = m_hi * b_hi;
        const uint64_t mid = (ll >> 32) + (uint32_t)lh + (uint32_t)hl;
        hi0 = hh + (lh >> 32) + (hl >> 32) + (mid >> 32);
    }
    {
        const uint64_t b_lo = (uint32_t)mul[1], b_hi = mul[1] >> 32;
        const uint64_t ll = m_lo * b_lo, lh = m_lo * b_hi, hl = m_hi * b_lo, hh = m_hi * b_hi;
        const uint64_t mid = (ll >> 32) + (uint32_t)lh + (uint32_t)hl;
        lo1 = (mid << 32) | (uint32_t)ll;
        hi1 = hh + (lh >> 32) + (hl >> 32) + (mid >> 32);
    }
    const uint64_t sum = hi0 + lo1;
    hi1 += sum < hi0;
    const int32_t s = j - 64;
    return (sum >> s) | (hi1 << (64 - s));
#endif
}

/* The shortest decimal digits * 10^exponent that read back as the finite, nonzero double of these bits. */
typedef struct {
    uint64_t digits;
    int32_t exponent;
} shortest_t;

static shortest_t shortest(uint64_t ieee_mantissa, uint32_t ieee_exponent) {
    int32_t e2;
    uint64_t m2;
    if (ieee_exponent == 0) { /* subnormal; two more bits for the interval's ends */
        e2 = 1 - EXPONENT_BIAS - MANTISSA_BITS - 2;
        m2 = ieee_mantissa;
    } else {
        e2 = (int32_t)ieee_exponent - EXPONENT_BIAS - MANTISSA_BITS - 2;
        m2 = (1ull << MANTISSA_BITS) | ieee_mantissa;
    }
    /* round-half-even on reading: an even mantissa owns the ends of its interval */
    const int accept_bounds = (m2 & 1) == 0;
    /* the interval [mv - 1 - mm_shift, mv + 2] / 4 (its lower half is narrower at a power of 2) */
    const uint64_t mv = 4 * m2;
    const uint32_t mm_shift = ieee_mantissa != 0 || ieee_exponent <= 1;

    uint64_t vr, vp, vm;
    int32_t e10;
    int vm_trailing_zeros = 0, vr_trailing_zeros = 0;
    if (e2 >= 0) {
        const uint32_t q = log10_pow2(e2) - (e2 > 3);
        e10 = (int32_t)q;
        const int32_t k = ROWFORMAT_POW5_INV_BITS + pow5_bits((int32_t)q) - 1;
        const int32_t i = -e2 + (int32_t)q + k;
        vr = mul_shift(4 * m2, ROWFORMAT_POW5_INV[q], i);
        vp = mul_shift(4 * m2 + 2, ROWFORMAT_POW5_INV[q], i);
        vm = mul_shift(4 * m2 - 1 - mm_shift, ROWFORMAT_POW5_INV[q], i);
        if (q <= 21) { /* at most one of mv, mp, mm is a multiple of 5 */
            const uint32_t mv_mod5 = (uint32_t)(mv % 5);
            if (mv_mod5 == 0)
                vr_trailing_zeros = multiple_of_pow5(mv, q);
            else if (accept_bounds)
                vm_trailing_zeros = multiple_of_pow5(mv - 1 - mm_shift, q);
            else
                vp -= (uint64_t)multiple_of_pow5(mv + 2, q);
        }
    } else {
        const uint32_t q = log10_pow5(-e2) - (-e2 > 1);
        e10 = (int32_t)q + e2;
        const int32_t i = -e2 - (int32_t)q;
        const int32_t k = pow5_bits(i) - ROWFORMAT_POW5_BITS;
        const int32_t j = (int32_t)q - k;
        vr = mul_shift(4 * m2, ROWFORMAT_POW5[i], j);
        vp = mul_shift(4 * m2 + 2, ROWFORMAT_POW5[i], j);
        vm = mul_shift(4 * m2 - 1 - mm_shift, ROWFORMAT_POW5[i], j);
        if (q <= 1) { /* mv = 4 m2 has two trailing zero bits; mm one if mm_shift; mp = mv + 2 one */
            vr_trailing_zeros = 1;
            if (accept_bounds)
                vm_trailing_zeros = mm_shift == 1;
            else
                --vp;
        } else if (q < 63) {
            vr_trailing_zeros = multiple_of_pow2(mv, q);
        }
    }

    /* remove digits while the interval's ends differ in what remains */
    int32_t removed = 0;
    uint64_t output;
    if (vm_trailing_zeros || vr_trailing_zeros) { /* the rare general case: exact ends and exact ties */
        uint32_t last_removed = 0;
        while (vp / 10 > vm / 10) {
            vm_trailing_zeros &= vm % 10 == 0;
            vr_trailing_zeros &= last_removed == 0;
            last_removed = (uint32_t)(vr % 10);
            vr /= 10, vp /= 10, vm /= 10;
            ++removed;
        }
        if (vm_trailing_zeros) {
            while (vm % 10 == 0) {
                vr_trailing_zeros &= last_removed == 0;
                last_removed = (uint32_t)(vr % 10);
                vr /= 10, vp /= 10, vm /= 10;
                ++removed;
            }
        }
        if (vr_trailing_zeros && last_removed == 5 && vr % 2 == 0)
            last_removed = 4; /* exactly halfway: round to even */
        output = vr + ((vr == vm && (!accept_bounds || !vm_trailing_zeros)) || last_removed >= 5);
    } else {
        int round_up = 0;
        if (vp / 100 > vm / 100) { /* two digits at a time first */
            round_up = vr % 100 >= 50;
            vr /= 100, vp /= 100, vm /= 100;
            removed += 2;
        }
        while (vp / 10 > vm / 10) {
            round_up = vr % 10 >= 5;
            vr /= 10, vp /= 10, vm /= 10;
            ++removed;
        }
        output = vr + (vr == vm || round_up);
    }
    shortest_t s = {output, e10 + removed};
    return s;
}

/* repr(x) at o (at most ROWFORMAT_MAX_CHARS characters, no terminator); returns the end */
static char *put_repr(char *o, double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    const uint64_t ieee_mantissa = bits & ((1ull << MANTISSA_BITS) - 1);
    const uint32_t ieee_exponent = (uint32_t)(bits >> MANTISSA_BITS) & 0x7ffu;
    const int negative = (int)(bits >> 63);
    if (ieee_exponent == 0x7ffu) { /* repr ignores the sign of a NaN */
        const char *s = ieee_mantissa ? "nan" : negative ? "-inf" : "inf";
        const size_t n = strlen(s);
        memcpy(o, s, n);
        return o + n;
    }
    if (negative)
        *o++ = '-';
    if (ieee_exponent == 0 && ieee_mantissa == 0) {
        memcpy(o, "0.0", 3);
        return o + 3;
    }
    const shortest_t s = shortest(ieee_mantissa, ieee_exponent);
    char digits[20];
    int nd = 0;
    for (uint64_t v = s.digits; v; v /= 10)
        digits[19 - nd++] = (char)('0' + v % 10);
    const char *d = digits + 20 - nd;
    const int decpt = nd + s.exponent; /* x = 0.d1d2... * 10^decpt */
    if (decpt <= -4 || decpt > 16) {   /* CPython's 'r' format: an exponent outside [1e-4, 1e16) */
        *o++ = d[0];
        if (nd > 1) {
            *o++ = '.';
            memcpy(o, d + 1, (size_t)nd - 1);
            o += nd - 1;
        }
        int e = decpt - 1;
        *o++ = 'e';
        *o++ = e < 0 ? '-' : '+';
        if (e < 0)
            e = -e;
        if (e >= 100)
            *o++ = (char)('0' + e / 100);
        *o++ = (char)('0' + e / 10 % 10);
        *o++ = (char)('0' + e % 10);
    } else if (decpt <= 0) { /* 0.000ddd */
        *o++ = '0', *o++ = '.';
        memset(o, '0', (size_t)-decpt);
        o += -decpt;
        memcpy(o, d, (size_t)nd);
        o += nd;
    } else if (decpt < nd) { /* dd.ddd */
        memcpy(o, d, (size_t)decpt);
        o += decpt;
        *o++ = '.';
        memcpy(o, d + decpt, (size_t)(nd - decpt));
        o += nd - decpt;
    } else { /* ddd000.0 */
        memcpy(o, d, (size_t)nd);
        o += nd;
        memset(o, '0', (size_t)(decpt - nd));
        o += decpt - nd;
        memcpy(o, ".0", 2);
        o += 2;
    }
    return o;
}

/* Python's repr is at most 24 characters ("-2.2250738585072014e-308"); one more for the comma or the newline */
#define ROWFORMAT_MAX_CHARS 24

/* Write rows x cols doubles (row-major) as CSV lines into out; returns the bytes written, or -1 if capacity is
 * below rows * (cols * (ROWFORMAT_MAX_CHARS + 1)) and nothing was written. */
int64_t carcosim_format_rows(const double *block, int64_t rows, int64_t cols, char *out, int64_t capacity) {
    if (rows < 0 || cols < 1 || capacity / (ROWFORMAT_MAX_CHARS + 1) / cols < rows)
        return -1;
    char *o = out;
    for (int64_t r = 0; r < rows; r++) {
        const double *row = block + r * cols;
        for (int64_t c = 0; c < cols; c++) {
            o = put_repr(o, row[c]);
            *o++ = c + 1 < cols ? ',' : '\n';
        }
    }
    return (int64_t)(o - out);
}

int64_t carcosim_format_max_chars(void) { return ROWFORMAT_MAX_CHARS + 1; }
