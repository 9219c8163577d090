"""A sweep described by a specification file: ``puma-cosim sweep --spec NAME|FILE``.

The spec (TOML) crosses scenarios, controllers and spreads with one Monte Carlo sample
of relative parameter changes. Keys (all required unless a default is given):

* ``format = "puma-cosim sweep spec"``, ``version = 1``; ``title`` (text);
* ``scenarios``: built-in scenario names; ``step``, ``stop`` [s] (default: the
  scenario's), ``algorithm`` (default ``jacobi``);
* ``samples`` (N >= 1), ``seed`` (integer), ``spreads`` (fractions in (0, 1));
* ``relative``: names ``instance.variable`` (a vector by its name, every element:
  ``plant.mass``); each element whose nominal value (the FMU's start value) is not
  zero is drawn uniformly within +-spread of it;
* ``set`` (optional table): start values of every run;
* ``[[controllers]]``: ``name``, ``controller`` (``fuzzy``, ``fuzzy-fixed``, ``pd``) and
  ``variant`` (a fuzzy parameter set; default ``calm``).

Draw i of element j is nominal_j (1 + spread u_ij) with u_ij uniform in [-1, 1] from
``random.Random(seed)``, element by element in the order of ``relative``, draw by draw:
the same u for every spread, scenario and controller (a paired comparison: a controller
meets the same plants as the others, the 20 % plants are the 50 % ones scaled down).
The runs go to Dask as any sweep's (``puma_cosim.study.sweep``); outputs: ``sweep.csv``
(a row per run: ``case``, ``scenario``, ``spread``, ``draw``, the drawn values, the
metrics), ``sweep.json`` (the spec, the counts, the wall time and per group the
distribution), ``summary.md`` (the table; for a spec that varies the plant only, also
what its plants are: ``puma_cosim.study.mc_analysis``) and ``cdf_<spread>.png`` (the
steady-state error's distribution per controller, A and B).
"""
from __future__ import annotations

import math
import random
import statistics
import tomllib
from dataclasses import dataclass
from pathlib import Path

from puma_cosim.study.sweep import Run, SweepError

SPECS = Path(__file__).with_name("specs")
BUILTIN = {path.stem: path for path in sorted(SPECS.glob("*.toml"))}
FORMAT = "puma-cosim sweep spec"
REQUIRED = ("format", "version", "title", "scenarios", "samples", "seed", "spreads",
            "relative", "controllers")
OPTIONAL = ("step", "stop", "algorithm", "set")
CONTROLLER_KEYS = ("name", "controller", "variant")


@dataclass(frozen=True)
class Case:
    """A controller of the spec: its label, ``--controller`` and ``--variant``."""

    name: str
    controller: str
    variant: str


@dataclass(frozen=True)
class Spec:
    """A checked specification (module docstring)."""

    path: str
    title: str
    scenarios: tuple[str, ...]
    cases: tuple[Case, ...]
    samples: int
    seed: int
    spreads: tuple[float, ...]
    relative: tuple[str, ...]
    step: float | None = None
    stop: float | None = None
    algorithm: str = "jacobi"
    fixed: tuple = ()

    def as_dict(self) -> dict:
        """The spec as sweep.json records it."""
        return {"spec": self.path, "title": self.title, "scenarios": list(self.scenarios),
                "controllers": [c.__dict__ for c in self.cases], "samples": self.samples,
                "seed": self.seed, "spreads": list(self.spreads),
                "relative": list(self.relative), "step_s": self.step, "stop_s": self.stop,
                "algorithm": self.algorithm, "set": dict(self.fixed)}


def locate(name: str) -> Path:
    """The file of ``--spec NAME|FILE``: a built-in spec's name, or a path."""
    if name in BUILTIN:
        return BUILTIN[name]
    path = Path(name)
    if not path.is_file():
        raise SweepError(f"--spec {name}: no such file, and not a built-in spec "
                         f"({', '.join(BUILTIN) or 'none'})")
    return path


def load(name: str) -> Spec:
    """The checked spec of ``--spec NAME|FILE`` (SweepError naming the first problem)."""
    from puma_cosim.study.scenarios import CONTROLLERS, SCENARIOS, VARIANTS

    path = locate(name)
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SweepError(f"{path}: not a TOML file ({error})") from None
    where = str(path)
    unknown = sorted(set(data) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise SweepError(f"{where}: unknown key(s) {', '.join(unknown)}")
    missing = [k for k in REQUIRED if k not in data]
    if missing:
        raise SweepError(f"{where}: missing key(s) {', '.join(missing)}")
    if data["format"] != FORMAT or data["version"] != 1:
        raise SweepError(f"{where}: format must be {FORMAT!r}, version 1")

    def check(ok: bool, text: str) -> None:
        if not ok:
            raise SweepError(f"{where}: {text}")
    names = data["scenarios"]
    check(isinstance(names, list) and names and all(n in SCENARIOS for n in names),
          f"scenarios must list built-in scenarios ({', '.join(SCENARIOS)}), got {names!r}")
    check(isinstance(data["samples"], int) and data["samples"] >= 1,
          f"samples must be a whole number >= 1, got {data['samples']!r}")
    check(isinstance(data["seed"], int), f"seed must be a whole number, got {data['seed']!r}")
    spreads = data["spreads"]
    check(isinstance(spreads, list) and spreads and all(
        isinstance(s, (int, float)) and 0.0 < s < 1.0 for s in spreads),
        f"spreads must be fractions in (0, 1), got {spreads!r}")
    relative = data["relative"]
    check(isinstance(relative, list) and relative and all(
        isinstance(r, str) and "." in r for r in relative),
        f"relative must list instance.variable names, got {relative!r}")
    for key in ("step", "stop"):
        value = data.get(key)
        check(value is None or (isinstance(value, (int, float)) and value > 0
                                and math.isfinite(value)),
              f"{key} must be a positive number of seconds, got {value!r}")
    algorithm = data.get("algorithm", "jacobi")
    check(algorithm in ("jacobi", "gauss-seidel"),
          f"algorithm must be jacobi or gauss-seidel, got {algorithm!r}")
    fixed = data.get("set", {})
    check(isinstance(fixed, dict), f"set must be a table of start values, got {fixed!r}")
    cases = []
    check(isinstance(data["controllers"], list) and data["controllers"],
          "controllers must be an array of tables ([[controllers]])")
    for entry in data["controllers"]:
        check(isinstance(entry, dict) and not set(entry) - set(CONTROLLER_KEYS)
              and {"name", "controller"} <= set(entry),
              f"a [[controllers]] entry needs name and controller (and variant), got "
              f"{entry!r}")
        case = Case(entry["name"], entry["controller"], entry.get("variant", "calm"))
        check(case.controller in CONTROLLERS,
              f"controller {case.controller!r} of {case.name!r}: one of {', '.join(CONTROLLERS)}")
        check(case.variant in VARIANTS,
              f"variant {case.variant!r} of {case.name!r}: one of {', '.join(VARIANTS)}")
        cases.append(case)
    check(len({c.name for c in cases}) == len(cases), "controller names must differ")
    return Spec(where, str(data["title"]), tuple(names), tuple(cases), data["samples"],
                data["seed"], tuple(float(s) for s in spreads), tuple(relative),
                data.get("step"), data.get("stop"), algorithm, tuple(fixed.items()))


def nominal(spec: Spec, fmu_dir) -> dict[str, float]:
    """``{element: nominal value}`` of the spec's ``relative`` names, from the FMUs' start
    values, zeros left out (a vector by its name gives each element)."""
    from puma_cosim.master.validate import read_model_descriptions
    from puma_cosim.master.variables import vector_shorthand
    from puma_cosim.study import scenarios
    from puma_cosim.study.sweep import _backend

    system = scenarios.system(scenarios.scenario(spec.scenarios[0]), Path(fmu_dir))
    mds = read_model_descriptions(system, _backend())
    variables = {inst: {v.name: v for v in md.modelVariables} for inst, md in mds.items()}
    out: dict[str, float] = {}
    for name in spec.relative:
        for element in vector_shorthand({name: 0.0}, mds):
            inst, _, var = element.partition(".")
            found = variables.get(inst, {}).get(var)
            if found is None or found.type != "Real" or found.causality != "parameter":
                raise SweepError(f"relative {name}: {element} is not a Real parameter of the "
                                 "system")
            value = float(found.start)
            if value != 0.0:
                out[element] = value
    return out


def unit_draws(spec: Spec, names) -> list[list[float]]:
    """u_ij uniform in [-1, 1]: ``spec.samples`` rows over ``names`` (module docstring)."""
    rng = random.Random(spec.seed)
    return [[rng.uniform(-1.0, 1.0) for _ in names] for _ in range(spec.samples)]


def plan(spec: Spec, fmu_dir) -> list[Run]:
    """Every run of ``spec``: spreads x scenarios x controllers x draws."""
    values = nominal(spec, fmu_dir)
    names = list(values)
    draws = unit_draws(spec, names)
    runs = []
    for spread in spec.spreads:
        for scenario in spec.scenarios:
            for case in spec.cases:
                for i, u in enumerate(draws):
                    drawn = {n: values[n] * (1.0 + spread * uj) for n, uj in zip(names, u)}
                    runs.append(Run(len(runs), scenario, case.controller, case.variant,
                                    spec.algorithm, spec.step, spec.stop,
                                    {**dict(spec.fixed), **drawn}, drawn,
                                    {"case": case.name, "scenario": scenario,
                                     "spread": spread, "draw": i}))
    return runs


# --------------------------------------------------------------------------- results
def analysable(spec: Spec) -> bool:
    """Whether :mod:`puma_cosim.study.mc_analysis` applies: the built-in scenarios' plant
    varied, nothing else."""
    return all(name.startswith("plant.") for name in spec.relative) and not spec.fixed


def _quantile(values: list[float], q: float) -> float:
    """The q-quantile of ``values`` (linear interpolation; nan if empty)."""
    if not values:
        return math.nan
    xs = sorted(values)
    pos = q * (len(xs) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def groups(rows: list[dict]) -> list[dict]:
    """Per (spread, scenario, controller): runs, failed, the share of calm runs, the
    steady-state max error's distribution over the finished runs and over the calm ones,
    the chattering and the peak voltage."""
    keyed: dict = {}
    for r in rows:
        keyed.setdefault((r["spread"], r["scenario"], r["case"]), []).append(r)
    out = []
    for (spread, scenario, case), mine in keyed.items():
        ok = [r for r in mine if r.get("status") == "ok"
              and isinstance(r.get("steady_state_max_error_m"), float)]
        calm = [r for r in ok if r.get("voltage_verdict") == "calm"]
        err = [r["steady_state_max_error_m"] for r in ok]
        step = [max(r[f"voltage_step_rms_V[{k}]"] for k in (1, 2, 3)) for r in ok]
        out.append({
            "spread": spread, "scenario": scenario, "case": case, "runs": len(mine),
            "failed": len(mine) - len(ok), "calm": len(calm),
            "calm_share": len(calm) / len(mine) if mine else math.nan,
            "error_m": {"min": min(err, default=math.nan), "p5": _quantile(err, 0.05),
                        "median": _quantile(err, 0.5), "p95": _quantile(err, 0.95),
                        "max": max(err, default=math.nan)},
            "calm_error_m": {"median": _quantile([r["steady_state_max_error_m"]
                                                  for r in calm], 0.5),
                             "max": max((r["steady_state_max_error_m"] for r in calm),
                                        default=math.nan)},
            "step_V": {"median": _quantile(step, 0.5), "max": max(step, default=math.nan)},
            "peak_voltage_V": max((r["peak_voltage_V"] for r in ok), default=math.nan),
            "messages": sorted({r.get("message", "") for r in mine if r not in ok})[:3]})
    return out


def table(stats: list[dict]) -> str:
    """:func:`groups` as Markdown, the share of calm runs beside every error figure."""
    from puma_cosim.study.metrics import millimetres as mm

    lines = ["| spread | scenario | controller | runs (failed) | calm runs | steady-state max "
             "[mm]: median, 95 %, max (all finished runs) | of the calm runs: median, max "
             "[mm] | largest RMS voltage change per step [V]: median, max | peak voltage "
             "[V] |", "|---|---|---|---|---|---|---|---|---|"]
    for g in stats:
        e, c, s = g["error_m"], g["calm_error_m"], g["step_V"]
        f = lambda x: "-" if not math.isfinite(x) else mm(1e3 * x)   # noqa: E731
        lines.append(
            f"| +-{100 * g['spread']:g} % | {g['scenario'][-1].upper()} | {g['case']} | "
            f"{g['runs']} ({g['failed']}) | {100 * g['calm_share']:.0f} % | "
            f"{f(e['median'])}, {f(e['p95'])}, {f(e['max'])} | {f(c['median'])}, "
            f"{f(c['max'])} | {s['median']:.2g}, {s['max']:.2g} | "
            f"{g['peak_voltage_V']:.3g} |")
    return "\n".join(lines)


def cdf_figures(rows: list[dict], out: Path, dpi: int = 100) -> list[Path]:
    """Per spread: the empirical CDF of the steady-state max error per controller, A and
    B side by side, over the finished runs (dotted: over the calm runs only)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    spreads = list(dict.fromkeys(r["spread"] for r in rows))
    scenario_names = list(dict.fromkeys(r["scenario"] for r in rows))
    cases = list(dict.fromkeys(r["case"] for r in rows))
    for spread in spreads:
        fig, axes = plt.subplots(1, len(scenario_names), figsize=(5 * len(scenario_names), 4),
                                 sharey=True, squeeze=False, layout="constrained")
        for ax, scenario in zip(axes[0], scenario_names):
            for i, case in enumerate(cases):
                mine = [r for r in rows if (r["spread"], r["scenario"], r["case"])
                        == (spread, scenario, case)]
                ok = [r for r in mine if r.get("status") == "ok"
                      and isinstance(r.get("steady_state_max_error_m"), float)]
                calm = sum(r.get("voltage_verdict") == "calm" for r in ok)
                for subset, style in ((ok, "-"), ([r for r in ok if r.get("voltage_verdict")
                                                   == "calm"], ":")):
                    xs = sorted(max(1e3 * r["steady_state_max_error_m"], 1e-6) for r in subset)
                    if xs:
                        ys = [(k + 1) / len(mine) for k in range(len(xs))]
                        ax.step(xs, ys, style, where="post", color=f"C{i}",
                                label=(f"{case} ({100 * calm / len(mine):.0f} % calm, "
                                       f"{len(mine) - len(ok)} failed)") if style == "-"
                                else None)
            ax.axvline(0.2, color="k", ls=":", lw=0.8)
            ax.set(xscale="log", title=f"{scenario}, +-{100 * spread:g} %",
                   xlabel="steady-state max error [mm] (floor 1e-6)")
            ax.legend(fontsize=7, loc="lower right")
        axes[0][0].set_ylabel("share of the runs")
        fig.suptitle("Monte Carlo of the plant's parameters: CDF over all runs (solid) and "
                     "the calm ones (dotted); 0.2 mm dotted", fontsize=9)
        path = out / f"cdf_{round(100 * spread)}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        written.append(path)
    return written


def median_wall(rows: list[dict]) -> float:
    """The median wall time of a run [s]."""
    walls = [r["wall_time_s"] for r in rows if isinstance(r.get("wall_time_s"), float)
             and math.isfinite(r["wall_time_s"])]
    return statistics.median(walls) if walls else math.nan


# --------------------------------------------------------------------------- the sweep
DOC_KEY = "monte-carlo"          # docs/reproduction.md's block for the built-in spec


def run(args, spec: Spec, runs: list[Run], fmu_dir, out: Path, docs: bool = False) -> int:
    """Run ``runs`` on Dask (``args.workers`` or ``args.scheduler``), write the outputs
    into ``out`` (module docstring; with ``docs`` also docs/reproduction.md's block and
    figures); the exit code (as :func:`puma_cosim.study.sweep.run_sweep`'s)."""
    import json
    import shutil
    import sys
    import time

    from puma_cosim.files import replacing, write_atomic
    from puma_cosim.study import compare
    from puma_cosim.study.sweep import ProgressBar, closing_line, dask_client, gather, \
        tally, write_csv

    out.mkdir(parents=True, exist_ok=True)
    where = args.scheduler or f"a local cluster of {args.workers} worker processes"
    print(f"{len(runs)} runs of {spec.path} on {where}", file=sys.stderr)
    started = time.perf_counter()
    with dask_client(args.workers, args.scheduler) as client:
        rows, stopped_by = gather(client, runs, fmu_dir, ProgressBar(len(runs)))
    wall = time.perf_counter() - started
    stats = groups(rows)
    summary = {"spec": spec.as_dict(), "scenario": Path(spec.path).stem, **tally(rows, stopped_by),
               "wall_time_s": wall, "median_run_wall_s": median_wall(rows),
               "workers": None if args.scheduler else args.workers,
               "scheduler": args.scheduler, "groups": stats}
    with replacing(out / "sweep.csv") as part:
        write_csv(rows, part)
    text = table(stats)
    if analysable(spec) and not stopped_by:
        from puma_cosim.study import mc_analysis

        facts = mc_analysis.analyse(rows, spec)
        text += "\n\n" + mc_analysis.table(rows, facts)
        summary["plants"] = {f"{k[0]}:{k[1]}": f for k, f in facts.items()}
    write_atomic(out / "summary.md", f"# {spec.title}\n\n{text}\n")
    figures = cdf_figures(rows, out)
    write_atomic(out / "sweep.json", json.dumps(summary, indent=2) + "\n")
    if docs and not stopped_by:
        compare.DOC_FIGURES.mkdir(parents=True, exist_ok=True)
        for path in figures:
            shutil.copyfile(path, compare.DOC_FIGURES / f"monte-carlo_{path.name}")
        compare.DOC.write_text(compare.replace_blocks(compare.DOC.read_text(),
                                                      {DOC_KEY: text}))
    print(text)
    return closing_line(summary, out, figures[0] if figures else None)
