"""Instructions of whole ``puma-cosim run`` processes, counted by cachegrind: figures the
machine's load does not move (wall times here drift 20-50 % with it).

Run: ``.venv/bin/python bench/instructions.py [--against PUMA_COSIM]`` (about 3 minutes;
needs valgrind). Builds paper-a's FMUs twice into a temporary folder, with the compiled
model code and with ``--model-code python``, and counts, after one warm-up run of each
(the cache's extraction, the bytecode):

* ``run --no-figures``: ``puma-cosim run paper-a.ssp --no-figures`` (2 s at 0.1 ms, the
  recorder at 1 ms), the compiled FMUs;
* ``run --no-figures, python FMUs``: the same with the FMUs of plain Python model code;
* ``one step``: the first case for one step (``--stop`` = h): what starting up costs.

Printed: the instructions [G] of each, and compiled / python. ``--against`` counts
another ``puma-cosim`` (another checkout's, say main's) on the same SSP files beside.
Instructions are not seconds: start-up (imports, loading shared libraries, files) runs
at fewer instructions per cycle than the stepping, so the wall-time ratio is larger than
this one (docs/performance.md).
"""
from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from paper_a import PROCESS_ENV, cli_command, paper_a_ssp  # noqa: E402

CASES = [("run --no-figures", "compiled", []),
         ("run --no-figures, python FMUs", "python", []),
         ("one step", "compiled", ["--stop", "1e-4"])]


def prepare(folder: Path) -> dict[str, Path]:
    """paper-a.ssp with compiled and with plain Python model code, in ``folder``."""
    return {kind: paper_a_ssp(folder / kind, model_code=kind) for kind in ("compiled", "python")}


def instructions(argv: list[str]) -> int:
    """The instructions cachegrind counts for the process ``argv`` (run once before)."""
    subprocess.run(argv, check=True, capture_output=True, env=PROCESS_ENV)
    proc = subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                           "--cachegrind-out-file=/dev/null", *argv],
                          capture_output=True, text=True, check=True, env=PROCESS_ENV)
    return int(re.search(r"I\s+refs:\s+([\d,]+)", proc.stderr).group(1).replace(",", ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--against", metavar="PUMA_COSIM",
                        help="another puma-cosim executable, counted beside")
    args = parser.parse_args()
    tools = [("", cli_command())] + ([(" @against", [args.against])] if args.against else [])
    with tempfile.TemporaryDirectory(prefix="bench_") as tmp:
        systems = prepare(Path(tmp))
        counts = {}
        for suffix, tool in tools:
            for case, kind, extra in CASES:
                out = Path(tmp) / "out" / f"{case}{suffix}".replace(" ", "_")
                counts[case + suffix] = instructions(
                    [*tool, "run", str(systems[kind]), "--no-figures", "--force",
                     "--out", str(out), *extra])
    print(f"{'case':<44}{'instructions [G]':>18}")
    for case, count in counts.items():
        print(f"{case:<44}{count / 1e9:>18.3f}")
    for suffix, _ in tools:
        ratio = counts["run --no-figures" + suffix] / counts["run --no-figures, python FMUs"
                                                             + suffix]
        print(f"compiled / python model code{suffix}: {ratio:.3f}")
    if args.against:
        for case, _, _ in CASES:
            print(f"{case}: this / against {counts[case] / counts[case + ' @against']:.3f}")


if __name__ == "__main__":
    main()
