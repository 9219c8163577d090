"""puma_cosim.files: whole files or none, whatever kills the writer."""
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from puma_cosim.files import replacing, write_atomic


def test_failed_json_write_leaves_the_previous_file_and_no_part(tmp_path, monkeypatch):
    target = tmp_path / "summary.json"
    write_atomic(target, json.dumps({"version": 1}))

    def half_then_fail(self, data, *args, **kwargs):
        with open(self, "wb") as f:
            f.write(data[: len(data) // 2])
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", half_then_fail)
    with pytest.raises(OSError):
        write_atomic(target, json.dumps({"version": 2, "pad": "x" * 1000}))
    monkeypatch.undo()
    assert json.loads(target.read_text()) == {"version": 1}
    assert list(tmp_path.iterdir()) == [target]


WRITER = """
import sys
from pathlib import Path
kind, target = sys.argv[1], Path(sys.argv[2])
if kind == "json":
    import json
    from puma_cosim.files import write_atomic
    n = 0
    while True:
        n += 1
        write_atomic(target, json.dumps({"n": n, "pad": ["x" * 100] * 20000}))
        print(n, flush=True)
else:
    import matplotlib.pyplot as plt
    from puma_cosim.study.plots import _save
    n = 0
    while True:
        n += 1
        fig, ax = plt.subplots(figsize=(12, 9))
        ax.plot(range(20000), [i % 97 for i in range(20000)])
        _save(fig, target)
        print(n, flush=True)
"""


@pytest.mark.parametrize("kind, name", [("json", "summary.json"), ("png", "path_3d.png")])
def test_kill_mid_write_never_leaves_a_half_written_file(kind, name, tmp_path):
    target = tmp_path / name
    for delay in (0.0, 0.013, 0.041):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, kind, str(target)],
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline()           # one complete write done ...
        time.sleep(delay)                       # ... and the next one under way
        proc.kill()
        proc.wait()
        proc.stdout.close()
        data = target.read_bytes()
        if kind == "json":
            assert json.loads(data)["pad"][-1] == "x" * 100
        else:
            assert data.startswith(b"\x89PNG") and data.endswith(b"IEND\xaeB`\x82")


def test_replacing_keeps_the_old_file_when_the_writer_raises(tmp_path):
    target = tmp_path / "f.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with replacing(target) as part:
            part.write_text("new, half")
            raise RuntimeError("disk full")
    assert target.read_text() == "old" and list(tmp_path.iterdir()) == [target]
