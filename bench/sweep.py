"""Sweep speed-up: 64 runs of paper-b on a local Dask cluster, 1 worker against 2.

Run: ``.venv/bin/python bench/sweep.py [--stop T] [--runs N]`` (default 64 runs of the
whole scenario, 2 s simulated at h = 1e-4 s, a Monte Carlo over the controller's a2 and
the scaling rate; about 2.5 min). Prints the wall time of each cluster size (cluster
start included, median of ``--reps``) and the speed-up, measured in this same run.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from puma_cosim.building import builder as build  # noqa: E402
from puma_cosim.study import scenarios, sweep  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=64)
    parser.add_argument("--stop", type=float, default=None, help="default: the scenario's")
    parser.add_argument("--reps", type=int, default=1)
    args = parser.parse_args()
    fmus = build.cached_fmus()
    runs = sweep.make_runs("paper-b", stop=args.stop, samples=args.runs, seed=1,
                           uniform={"controller.a2": [0.2, 0.45], "controller.rate": [0, 20]})
    walls: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(args.reps):
        for workers in (1, 2):
            started = time.perf_counter()
            rows = sweep.execute(runs, fmus, workers=workers)
            walls[workers].append(time.perf_counter() - started)
            ok = sum(r["status"] == "ok" for r in rows)
            print(f"{workers} worker(s): {walls[workers][-1]:.1f} s, {ok}/{len(rows)} ok, "
                  f"{len({r.get('worker_pid') for r in rows})} worker processes used",
                  file=sys.stderr)
    one, two = statistics.median(walls[1]), statistics.median(walls[2])
    per_run = statistics.median(r["wall_time_s"] for r in rows)
    stop = args.stop if args.stop is not None else scenarios.scenario("paper-b").stop_time
    print(f"{args.runs} runs of paper-b, {stop} s simulated each, h = 1e-4 s")
    print(f"1 worker : {one:7.1f} s wall")
    print(f"2 workers: {two:7.1f} s wall")
    print(f"speed-up : {one / two:7.2f}x   (target >= 1.8)")
    print(f"median run inside a worker: {per_run:.3f} s")


if __name__ == "__main__":
    main()
