"""The child channel's codec (cosim/building/native/wire.c): every operation's payload
round-trips bit for bit, and the limits hold (the 512 KiB cap of one call, reads past a
payload's end, malformed payloads), compiled with AddressSanitizer and UBSan so that an
out-of-bounds access fails the test too."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from puma_cosim.building.shim import NATIVE

HERE = Path(__file__).parents[1] / "c_host"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                                reason="the native layer is built on Linux with gcc")


def test_every_payload_round_trips_within_its_limits(tmp_path):
    exe = tmp_path / "wire_roundtrip"
    subprocess.run(["gcc", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-std=gnu11",
                    "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-I", str(NATIVE),
                    "-o", str(exe), str(HERE / "wire_roundtrip.c"), str(NATIVE / "wire.c"), "-lm"],
                   check=True)
    proc = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60,
                          env={"ASAN_OPTIONS": "detect_leaks=1"})
    failed = [line for line in proc.stdout.splitlines() if line.startswith("FAIL")]
    assert proc.returncode == 0 and not failed, proc.stdout + proc.stderr
    checks = [line for line in proc.stdout.splitlines() if line.startswith("ok ")]
    assert len(checks) >= 30 and proc.stdout.rstrip().endswith("0 failed")
