/* The layout of Python's float repr, once for every C writer of it: the native FMUs' messages (cc_repr in
 * carcosim_core.c) and the rows of results.csv that the master's C kernel writes (src/carcosim/cosim/_rowformat.cpp).
 *
 * repr(x) is the shortest decimal that reads back as x (of those, the closest to x). Neither writer computes those
 * digits itself: each takes them from a maintained library in scientific form, "[-]d[.ddd]e[+-]dd" (the FMUs from
 * libc's printf "%.*e" at the first precision that strtod reads back as x; the kernel from C++17's std::to_chars).
 * This lays them out as CPython's float.__repr__ does: positional for 1e-4 <= |x| < 1e16 ("0.0001", "1234.5",
 * "2.0"), else with an exponent of at least two digits ("1e-05", "1.5e+16"); "-0.0", "nan", "inf", "-inf".
 * Plain C99 that also compiles as C++; no allocation, no locale.
 */
#ifndef CARCOSIM_REPR_LAYOUT_H
#define CARCOSIM_REPR_LAYOUT_H

#include <math.h>
#include <string.h>

/* repr(x) is at most 24 characters ("-2.2250738585072014e-308") */
#define CC_REPR_MAX_CHARS 24

/* repr(x) at o, no terminator; returns the end. sci holds x's shortest round-trip digits in scientific form (trailing
 * zeros of the digits allowed); it is not read when x is a NaN or an infinity. */
static inline char *cc_repr_layout(char *o, double x, const char *sci) {
    if (isnan(x)) { /* repr ignores the sign of a NaN */
        memcpy(o, "nan", 3);
        return o + 3;
    }
    if (isinf(x)) {
        if (x < 0)
            *o++ = '-';
        memcpy(o, "inf", 3);
        return o + 3;
    }
    const char *s = sci;
    if (*s == '-')
        *o++ = *s++;
    char digits[20];
    int nd = 0;
    for (; *s && *s != 'e'; s++)
        if (*s != '.' && nd < 20)
            digits[nd++] = *s;
    while (nd > 1 && digits[nd - 1] == '0')
        nd--;
    int exp10 = 0, exp_negative = s[0] == 'e' && s[1] == '-';
    for (s += *s ? 2 : 0; *s >= '0' && *s <= '9'; s++)
        exp10 = 10 * exp10 + (*s - '0');
    if (exp_negative)
        exp10 = -exp10;
    const int decpt = exp10 + 1; /* x = 0.d1d2... * 10^decpt */
    if (decpt <= -4 || decpt > 16) { /* CPython's 'r' format: an exponent outside [1e-4, 1e16) */
        *o++ = digits[0];
        if (nd > 1) {
            *o++ = '.';
            memcpy(o, digits + 1, (size_t)nd - 1);
            o += nd - 1;
        }
        int e = exp10 < 0 ? -exp10 : exp10;
        *o++ = 'e';
        *o++ = exp10 < 0 ? '-' : '+';
        if (e >= 100)
            *o++ = (char)('0' + e / 100);
        *o++ = (char)('0' + e / 10 % 10);
        *o++ = (char)('0' + e % 10);
    } else if (decpt <= 0) { /* 0.000ddd */
        *o++ = '0', *o++ = '.';
        memset(o, '0', (size_t)-decpt);
        o += -decpt;
        memcpy(o, digits, (size_t)nd);
        o += nd;
    } else if (decpt < nd) { /* dd.ddd */
        memcpy(o, digits, (size_t)decpt);
        o += decpt;
        *o++ = '.';
        memcpy(o, digits + decpt, (size_t)(nd - decpt));
        o += nd - decpt;
    } else { /* ddd000.0 */
        memcpy(o, digits, (size_t)nd);
        o += nd;
        memset(o, '0', (size_t)(decpt - nd));
        o += decpt - nd;
        memcpy(o, ".0", 2);
        o += 2;
    }
    return o;
}

#endif
