/*
 * rows.c -- recorded rows as CSV text, every value as Python's repr() writes it.
 *
 * repr() of a float is the shortest decimal that reads back as the same double
 * (David Gay's dtoa, mode 0), laid out by Python's rules (Objects/floatobject.c,
 * Python/pystrtod.c): an exponent when the decimal point lies more than 16 digits to
 * the right of the first digit or 4 or more to its left ("1e+16", "1e-05"), else
 * plain digits, with ".0" after an integer. The shortest digits come from Ryu
 * (ryu/, Ulf Adams 2018, Boost Software License 1.0, unchanged): the same digits as
 * dtoa, about 20 times faster, so writing the rows costs little beside the stepping.
 * tests/master/test_rows.py compares the text with repr() on every kind of double.
 */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "ryu/d2s.c"   /* d2d and d2d_small_int are static: included, not linked */

#define ROW_VALUE_MAX 25   /* "-2.2250738585072014e-308" and its separator */

/* The shortest round-trip digits of a finite, nonzero |x|: x = digits * 10^exponent. */
static floating_decimal_64 shortest(uint64_t mantissa, uint32_t exponent)
{
    floating_decimal_64 v;
    if (!d2d_small_int(mantissa, exponent, &v)) return d2d(mantissa, exponent);
    while (v.mantissa % 10 == 0) { /* an integer: its trailing zeros into the exponent */
        v.mantissa /= 10;
        v.exponent++;
    }
    return v;
}

/* repr(x) at p; its length. */
static size_t put_repr(double x, char *p)
{
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    const uint64_t mantissa = bits & ((1ull << DOUBLE_MANTISSA_BITS) - 1);
    const uint32_t exponent = (uint32_t)(bits >> DOUBLE_MANTISSA_BITS) & 0x7ff;
    char *const start = p;
    if (exponent == 0x7ff && mantissa) {
        memcpy(p, "nan", 3);
        return 3;
    }
    if (bits >> 63) *p++ = '-';
    if (exponent == 0x7ff) {
        memcpy(p, "inf", 3);
        return (size_t)(p + 3 - start);
    }
    if (exponent == 0 && mantissa == 0) {
        memcpy(p, "0.0", 3);
        return (size_t)(p + 3 - start);
    }
    const floating_decimal_64 v = shortest(mantissa, exponent);
    char digits[17];
    const int n = (int)decimalLength17(v.mantissa);
    uint64_t m = v.mantissa;
    for (int k = n - 1; k >= 0; k--, m /= 10) digits[k] = (char)('0' + m % 10);
    const int point = v.exponent + n;   /* x = 0.digits * 10^point */
    if (point <= -4 || point > 16) {    /* d.ddde+XX */
        *p++ = digits[0];
        if (n > 1) {
            *p++ = '.';
            memcpy(p, digits + 1, (size_t)(n - 1));
            p += n - 1;
        }
        int e = point - 1;
        *p++ = 'e';
        *p++ = e < 0 ? '-' : '+';
        e = e < 0 ? -e : e;
        if (e >= 100) *p++ = (char)('0' + e / 100);
        *p++ = (char)('0' + e / 10 % 10);
        *p++ = (char)('0' + e % 10);
    } else if (point <= 0) {            /* 0.000ddd */
        *p++ = '0';
        *p++ = '.';
        memset(p, '0', (size_t)-point);
        p += -point;
        memcpy(p, digits, (size_t)n);
        p += n;
    } else if (point >= n) {            /* ddd000.0 */
        memcpy(p, digits, (size_t)n);
        p += n;
        memset(p, '0', (size_t)(point - n));
        p += point - n;
        memcpy(p, ".0", 2);
        p += 2;
    } else {                            /* ddd.ddd */
        memcpy(p, digits, (size_t)point);
        p += point;
        *p++ = '.';
        memcpy(p, digits + point, (size_t)(n - point));
        p += n - point;
    }
    return (size_t)(p - start);
}

/* The rows * columns doubles of `values` (row after row) as CSV lines: each value as
 * repr(), separated by ',', each row ended by '\n'. `out` holds at least
 * ROW_VALUE_MAX * rows * columns bytes; returns the bytes written. */
__attribute__((visibility("default")))
size_t rows_csv(const double *values, size_t rows, size_t columns, char *out)
{
    char *p = out;
    for (size_t r = 0; r < rows; r++) {
        for (size_t c = 0; c < columns; c++) {
            p += put_repr(values[r * columns + c], p);
            *p++ = ',';
        }
        if (columns) p[-1] = '\n';
        else *p++ = '\n';
    }
    return (size_t)(p - out);
}

__attribute__((visibility("default")))
size_t rows_value_max(void)
{
    return ROW_VALUE_MAX;
}
