"""What carrying a Python costs this master's own runs.

Each FMU carries its Python (``binaries/linux64/python/``, 8 MB zipped); the master does
not extract it where its own interpreter serves the FMU. This times ``puma-cosim run`` of
scenario A's system file (2 s at h = 0.1 ms, results and figures written) with the FMUs
as built, against the same system whose FMUs have the carried Python removed (the FMUs
as they were before they carried one), interleaved, in one run:

    python bench/carried_python.py [--repeat N]
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path


def without_carried_python(ssp: Path, out: Path) -> Path:
    """A copy of ``ssp`` whose FMUs lack binaries/linux64/python/."""
    import io

    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename.endswith(".fmu"):
                buffer = io.BytesIO()
                with zipfile.ZipFile(io.BytesIO(data)) as fin, zipfile.ZipFile(buffer, "w") as fout:
                    for member in fin.infolist():
                        if not member.filename.startswith("binaries/linux64/python/"):
                            fout.writestr(member, fin.read(member))
                data = buffer.getvalue()
            zout.writestr(info, data)
    return out


def run(cli: list[str], ssp: Path, out: Path) -> float:
    t0 = time.perf_counter()
    subprocess.run([*cli, "run", str(ssp), "--out", str(out), "--force"], check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    cli = [sys.executable, "-m", "puma_cosim.cli"]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        subprocess.run([*cli, "build", "--out", str(tmp / "fmus")], check=True, capture_output=True)
        carried = tmp / "fmus" / "paper-a.ssp"
        bare = without_carried_python(carried, tmp / "paper-a-bare.ssp")
        print(f"paper-a.ssp: {carried.stat().st_size / 2**20:.1f} MiB as built, "
              f"{bare.stat().st_size / 2**20:.1f} MiB without the carried Python")
        times = {"carried": [], "bare": []}
        run(cli, carried, tmp / "warm")
        for _ in range(args.repeat):
            times["bare"].append(run(cli, bare, tmp / "bare"))
            times["carried"].append(run(cli, carried, tmp / "carried"))
    for name, t in times.items():
        print(f"{name:8s} median {statistics.median(t):.3f} s  (min {min(t):.3f}, max {max(t):.3f}, n={len(t)})")
    ratio = statistics.median(times["carried"]) / statistics.median(times["bare"])
    print(f"as built / without the carried Python: {ratio:.3f}")


if __name__ == "__main__":
    main()
