/*
 * Round trips of every child-channel payload through the codec of the native layer
 * (cosim/building/native/wire.c), and its limits: the 512 KiB cap of one call, reads
 * past a payload's end, malformed payloads. Compiled with wire.c by
 * tests/fmus/test_wire.py; prints "ok NAME" or "FAIL NAME: what" per check, exit 1 on
 * any failure.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "wire.h"

static int failures;
static struct channel *ch;

static void check(int ok, const char *name, const char *what)
{
    if (ok) printf("ok %s\n", name);
    else printf("FAIL %s: %s\n", name, what);
    failures += !ok;
}

/* The payload written into the channel, as the other side reads it. */
static wire sent(const wire *w)
{
    ch->len = w->len;
    return wire_in(ch);
}

static int same_double(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

static void test_create(void)
{
    char why[256];
    wire w = wire_out(ch);
    const char *name, *res;
    check(wire_put_create(&w, "inst \xc3\xa9", "/tmp/r es", why, sizeof why) == 0, "create put", why);
    wire r = sent(&w);
    check(wire_take_create(&r, &name, &res) == 0 && strcmp(name, "inst \xc3\xa9") == 0 &&
          strcmp(res, "/tmp/r es") == 0 && r.pos == r.len, "create round trip", "fields differ");
    char *big = malloc(WIRE_CAP);
    memset(big, 'x', WIRE_CAP - 3);
    big[WIRE_CAP - 3] = '\0'; /* WIRE_CAP - 3 + 1 bytes, with "y" + NUL: exactly the cap */
    w = wire_out(ch);
    check(wire_put_create(&w, big, "y", why, sizeof why) == 0 && w.len == WIRE_CAP, "create at the cap", why);
    w = wire_out(ch);
    check(wire_put_create(&w, big, "yz", why, sizeof why) != 0 && strstr(why, "524289 bytes in one call"),
          "create over the cap refused", why);
    free(big);
    r = wire_in(ch);
    ch->len = 3;
    memcpy(ch->data, "abc", 3); /* no NUL inside the payload */
    r = wire_in(ch);
    check(wire_take_create(&r, &name, &res) != 0, "create without NUL refused", "accepted");
}

static void test_setup_and_step(void)
{
    wire w = wire_out(ch);
    wire_setup a = {-0.0, 1e300, 5e-324, 1, 0}, b;
    check(wire_put_setup(&w, &a) == 0, "setup put", "failed");
    wire r = sent(&w);
    check(wire_take_setup(&r, &b) == 0 && same_double(a.start, b.start) && same_double(a.stop, b.stop) &&
          same_double(a.tol, b.tol) && b.stop_defined == 1 && b.tol_defined == 0,
          "setup round trip (bits)", "differs");
    ch->len = w.len - 1;
    r = wire_in(ch);
    check(wire_take_setup(&r, &b) != 0, "setup truncated refused", "accepted");
    w = wire_out(ch);
    double t = 0.1 + 0.2, h = nan(""), t2, h2;
    wire_put_step(&w, t, h);
    r = sent(&w);
    check(wire_take_step(&r, &t2, &h2) == 0 && same_double(t, t2) && same_double(h, h2), "step round trip",
          "differs");
}

static void test_refs_and_values(void)
{
    char why[256];
    const size_t most = (WIRE_CAP - 4) / 4;
    uint32_t *vr = malloc(4 * (most + 1));
    for (size_t i = 0; i <= most; i++) vr[i] = (uint32_t)(i * 2654435761u);
    wire w = wire_out(ch);
    check(wire_put_refs(&w, vr, most, why, sizeof why) == 0 && w.len == WIRE_CAP, "refs at the cap", why);
    wire r = sent(&w);
    const char *got;
    uint32_t n;
    int same = wire_take_refs(&r, &got, &n) == 0 && n == most;
    for (size_t i = 0; same && i < n; i++) same = wire_ref(got, i) == vr[i];
    check(same, "refs round trip", "differ");
    w = wire_out(ch);
    check(wire_put_refs(&w, vr, most + 1, why, sizeof why) != 0, "refs over the cap refused", "accepted");
    w = wire_out(ch);
    wire_put_refs(&w, vr, 0, why, sizeof why);
    r = sent(&w);
    check(wire_take_refs(&r, &got, &n) == 0 && n == 0, "no refs", "failed");
    uint32_t lie = 1000; /* more references claimed than the payload holds */
    memcpy(ch->data, &lie, 4);
    ch->len = 8;
    r = wire_in(ch);
    check(wire_take_refs(&r, &got, &n) != 0, "refs past the payload refused", "accepted");

    double reals[3] = {1.5, -0.0, INFINITY}, reals2[3];
    int32_t ints[3] = {-2147483647 - 1, 0, 7}, ints2[3];
    const char *texts[3] = {"a", NULL, "\xe2\x82\xac 100 %s %n"}, *texts2[3];
    w = wire_out(ch);
    wire_put_refs(&w, vr, 3, why, sizeof why);
    wire_put_values(&w, WIRE_F64, reals, 3, why, sizeof why);
    wire_put_values(&w, WIRE_I32, ints, 3, why, sizeof why);
    wire_put_values(&w, WIRE_STRING, texts, 3, why, sizeof why);
    r = sent(&w);
    int ok = wire_take_refs(&r, &got, &n) == 0 && n == 3 && wire_take_values(&r, WIRE_F64, reals2, 3) == 0 &&
             wire_take_values(&r, WIRE_I32, ints2, 3) == 0 && wire_take_values(&r, WIRE_STRING, texts2, 3) == 0;
    for (int i = 0; ok && i < 3; i++)
        ok = same_double(reals[i], reals2[i]) && ints[i] == ints2[i] &&
             strcmp(texts[i] ? texts[i] : "", texts2[i]) == 0;
    check(ok && r.pos == r.len, "values round trip (f64, i32, strings; NULL as \"\")", "differ");
    check(wire_take_values(&r, WIRE_F64, reals2, 1) != 0, "values past the payload refused", "accepted");

    double *many = calloc(WIRE_CAP / 8 + 1, 8);
    w = wire_out(ch);
    check(wire_put_values(&w, WIRE_F64, many, WIRE_CAP / 8, why, sizeof why) == 0, "reals at the cap", why);
    w = wire_out(ch);
    check(wire_put_values(&w, WIRE_F64, many, WIRE_CAP / 8 + 1, why, sizeof why) != 0,
          "reals over the cap refused", "accepted");
    char *big = malloc(WIRE_CAP);
    memset(big, 's', WIRE_CAP - 1);
    big[WIRE_CAP - 1] = '\0';
    const char *one[2] = {big, ""};
    w = wire_out(ch);
    check(wire_put_values(&w, WIRE_STRING, one, 1, why, sizeof why) == 0, "a string at the cap", why);
    w = wire_out(ch);
    check(wire_put_values(&w, WIRE_STRING, one, 2, why, sizeof why) != 0, "strings over the cap refused",
          "accepted");
    free(big);
    free(many);
    free(vr);
}

static void test_handles_and_bytes(void)
{
    char why[256];
    wire w = wire_out(ch);
    uint64_t h = 0x8000000000000001ull, h2 = 0;
    wire_put_handle(&w, h);
    wire r = sent(&w);
    check(wire_take_handle(&r, &h2) == 0 && h == h2, "handle round trip", "differs");
    check(wire_take_handle(&r, &h2) != 0, "handle past the payload refused", "accepted");
    char *bytes = malloc(WIRE_CAP + 1);
    for (size_t i = 0; i <= WIRE_CAP; i++) bytes[i] = (char)(i * 31);
    w = wire_out(ch);
    check(wire_put_bytes(&w, bytes, WIRE_CAP, why, sizeof why) == 0, "bytes at the cap", why);
    r = sent(&w);
    const char *got;
    size_t n;
    wire_take_bytes(&r, &got, &n);
    check(n == WIRE_CAP && memcmp(got, bytes, n) == 0, "bytes round trip", "differ");
    w = wire_out(ch);
    check(wire_put_bytes(&w, bytes, WIRE_CAP + 1, why, sizeof why) != 0, "bytes over the cap refused",
          "accepted");
    w = wire_out(ch);
    wire_put_bytes(&w, bytes, 0, why, sizeof why);
    r = sent(&w);
    wire_take_bytes(&r, &got, &n);
    check(n == 0, "no bytes", "some");
    free(bytes);
}

static void test_logs(void)
{
    static char logs[WIRE_CAP];
    wire w = wire_buffer(logs, sizeof logs, 0);
    check(wire_put_log(&w, 1, "logStatusWarning", "careful: 100 %") == 0 && wire_put_log(&w, 0, NULL, "plain") == 0,
          "logs put", "failed");
    size_t used = w.len;
    char *big = malloc(WIRE_CAP);
    memset(big, 'm', WIRE_CAP - 1);
    big[WIRE_CAP - 1] = '\0';
    check(wire_put_log(&w, 3, "logStatusError", big) != 0 && w.len == used, "a log record that does not fit is "
          "dropped whole", "written");
    free(big);
    /* the reply: a payload of 5 bytes, then the records */
    ch->len = 5;
    memcpy(ch->data + 5, logs, used);
    ch->log_len = used;
    wire r = wire_logs_in(ch);
    int32_t status;
    const char *category, *text;
    int ok = wire_next_log(&r, &status, &category, &text) == 0 && status == 1 &&
             strcmp(category, "logStatusWarning") == 0 && strcmp(text, "careful: 100 %") == 0 &&
             wire_next_log(&r, &status, &category, &text) == 0 && status == 0 && *category == '\0' &&
             strcmp(text, "plain") == 0 && wire_next_log(&r, &status, &category, &text) != 0;
    check(ok, "logs round trip", "differ");
    ch->log_len = used - 1; /* the last record cut: its text has no NUL */
    r = wire_logs_in(ch);
    ok = wire_next_log(&r, &status, &category, &text) == 0 && wire_next_log(&r, &status, &category, &text) != 0;
    check(ok, "a cut log record is not read", "read");
    ch->log_len = CHANNEL_DATA; /* more than the channel holds after the payload */
    r = wire_logs_in(ch);
    check(r.len == 0, "a log length past the channel is taken as none", "read");
}

int main(void)
{
    ch = calloc(1, sizeof *ch);
    if (!ch) return 2;
    test_create();
    test_setup_and_step();
    test_refs_and_values();
    test_handles_and_bytes();
    test_logs();
    free(ch);
    printf("%d failed\n", failures);
    return failures != 0;
}
