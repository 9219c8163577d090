"""The recorder's rows as text (cosim/master/native/rows.c): every double exactly as
Python's ``repr`` writes it, compiled (Ryu's shortest digits) and without a compiler."""
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

from puma_cosim.master import Simulation, stepping
from puma_cosim.master.recorders import Recorder, csv_rows, read_results
from fake_fmu import FakeBackend
from test_recorders import QUIET, chain


def as_repr(rows: np.ndarray) -> bytes:
    return "".join(",".join(map(repr, row)) + "\n" for row in rows.tolist()).encode()


def tens_and_neighbours() -> np.ndarray:
    tens = np.array([10.0 ** k for k in range(-323, 309)])
    return np.concatenate([tens, np.nextafter(tens, np.inf), np.nextafter(tens, -np.inf)])


def powers_of_two() -> np.ndarray:
    twos = np.ldexp(1.0, np.arange(-1074, 1024))
    return np.concatenate([twos, -twos, np.nextafter(twos, 0.0)])


EDGES = [0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 1 / 3, 2 / 3, 0.30000000000000004, 100.0, 123456.0,
         1e15, 1e16, 9999999999999998.0, 2.0 ** 53, 2.0 ** 53 + 2, 9007199254740993.0,
         1e22, 1e23, 12345678901234567890.0, 1e-4, 1e-5, 0.00012345, 1.5e-300, 1e100,
         5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308,
         sys.float_info.max, -sys.float_info.max, math.inf, -math.inf, math.nan, math.pi,
         -math.e]


@pytest.mark.parametrize("values", [
    np.random.default_rng(7).integers(0, 2 ** 64, 400_000, dtype=np.uint64).view(np.float64),
    np.arange(-50_000, 50_000, dtype=np.float64),
    (np.random.default_rng(8).integers(-10 ** 6, 10 ** 6, 200_000)
     / 10.0 ** np.random.default_rng(9).integers(0, 22, 200_000)),
    tens_and_neighbours(), powers_of_two(), np.array(EDGES)],
    ids=["random-bits", "integers", "short-decimals", "powers-of-ten", "powers-of-two", "edges"])
def test_compiled_rows_are_repr_of_every_kind_of_double(values):
    rows = values[:len(values) // 4 * 4].reshape(-1, 4)
    assert csv_rows(rows) == as_repr(rows)


def test_without_a_compiler_the_rows_are_the_same_text(monkeypatch, tmp_path):
    rows = np.array([EDGES[:6], EDGES[6:12]])
    compiled = csv_rows(rows)
    monkeypatch.setattr(stepping, "_LIB", RuntimeError("no C compiler (cc) here"))
    assert csv_rows(rows) == compiled == as_repr(rows)
    assert csv_rows(rows[:, :0]) == b"\n\n" and csv_rows(rows[:0]) == b""


def test_a_recorded_file_is_the_same_with_and_without_the_compiled_rows(monkeypatch, tmp_path):
    def record(path):
        Simulation(chain(), 0.1, 3.0, observers=[Recorder(path, interval=2, flush_rows=4)],
                   backend=FakeBackend(), **QUIET).run()
        return path.read_bytes()

    compiled = record(tmp_path / "compiled.csv")
    monkeypatch.setattr(stepping, "_LIB", RuntimeError("no C compiler (cc) here"))
    assert record(tmp_path / "repr.csv") == compiled
    assert len(read_results(tmp_path / "repr.csv")) == 16


DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
size_t rows_csv(const double *values, size_t rows, size_t columns, char *out);
int main(void)
{
    static double v[1 << 17];
    size_t n = fread(v, sizeof *v, sizeof v / sizeof *v, stdin) / 4 * 4;
    char *out = malloc(25 * n);          /* ROW_VALUE_MAX per value, not a byte more */
    size_t k = rows_csv(v, n / 4, 4, out);
    fwrite(out, 1, k, stdout);
    free(out);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc with the sanitizers")
def test_the_compiled_rows_run_clean_under_address_and_undefined_sanitizers(tmp_path):
    driver = tmp_path / "driver.c"
    driver.write_text(DRIVER)
    exe = tmp_path / "rows"
    subprocess.run(["gcc", "-O1", "-g", "-fsanitize=address,undefined", "-fno-omit-frame-pointer",
                    "-fno-sanitize-recover=all", "-I", str(stepping.NATIVE), "-o", str(exe),
                    str(stepping.NATIVE / "rows.c"), str(driver)], check=True)
    values = np.concatenate([
        np.random.default_rng(3).integers(0, 2 ** 64, 100_000, dtype=np.uint64).view(np.float64),
        powers_of_two()[:8_000], np.array(EDGES)])
    values = values[:len(values) // 4 * 4]
    run = subprocess.run([str(exe)], input=values.tobytes(), capture_output=True, timeout=120)
    assert run.returncode == 0 and not run.stderr, run.stderr.decode()[-2000:]
    assert run.stdout == as_repr(values.reshape(-1, 4))
