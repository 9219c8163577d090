"""The study's commands: ``design-pd``, ``design-fuzzy``, ``compare``, ``fuzzy-figures``,
``sweep``."""
from __future__ import annotations

import dataclasses
import json
import os
import signal
import sys
from pathlib import Path

from puma_cosim.cli.common import (EXIT_OK, UsageError, count, interrupt_on, parse_set,
                                   positive, refuse_other_configuration, scenario_fmus,
                                   system_file, variant_help, writable_folder)
from puma_cosim.cli.locking import lock_out
from puma_cosim.files import write_atomic


def add_parsers(sub) -> None:
    """The study's sub-commands (``sub``: :class:`puma_cosim.cli.common.Commands`)."""
    design = sub.add("design-pd", help="per-joint PD design: gains, margins, largest stable "
                     "gain against h, Bode and step figures")
    if design is not None:
        design.add_argument("--zeta", type=positive, default=0.7,
                            help="damping of the dominant closed-loop pair (default 0.7)")
        design.add_argument("--step", type=positive, default=1e-4,
                            help="communication step of the sampled-loop margins [s]")
        design.add_argument("--out", type=Path, default=Path("results/pd-design"),
                            help="output folder (default: results/pd-design)")
        design.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
        design.set_defaults(command=design_pd)

    fuzzy = sub.add("design-fuzzy", help="derive the calm and extended fuzzy sets from the "
                    "sampled joint loops' margins")
    if fuzzy is not None:
        fuzzy.add_argument("--out", type=Path, default=Path("results/fuzzy-design"),
                           help="output folder (default: results/fuzzy-design)")
        fuzzy.add_argument("--step", type=positive, metavar="H",
                           help="derive the calm and extended sets for this communication "
                           "step [s] (one bound per joint; with --algorithm) instead of the "
                           "1 ms worst case")
        fuzzy.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default="jacobi",
                           help="with --step: the exchange algorithm (default: jacobi)")
        fuzzy.add_argument("--table", action="store_true",
                           help="derive every step of the shipped table of step-aware sets "
                           "and write it to --out/fuzzy_sets.json (about 10 min; copy it "
                           "over cosim/study/data/fuzzy_sets.json to ship it)")
        fuzzy.set_defaults(command=design_fuzzy)

    compare = sub.add("compare", help="reproduce scenarios A and B: tables, figures, "
                      "convergence against the monolithic reference, study")
    if compare is not None:
        _compare_arguments(compare)

    front = sub.add("frontier", help="the calm frontier: steady-state error against the "
                    "phase margin kept (30, 20, 10, 5 deg) at 0.1 ms and 1 ms")
    if front is not None:
        front.add_argument("--out", type=Path, default=Path("results/frontier"),
                           help="output folder (default: results/frontier)")
        front.add_argument("--docs", action="store_true",
                           help="also rewrite docs/reproduction.md's frontier table and figure")
        front.set_defaults(command=frontier_main)

    figures = sub.add("fuzzy-figures",
                      help="membership functions and rule surface (paper Figs. 4, 5)")
    if figures is not None:
        figures.add_argument("--out", type=Path, default=Path("results/fuzzy"),
                             help="output folder (default: results/fuzzy)")
        figures.set_defaults(command=fuzzy_figures)

    sweep = sub.add("sweep", help="grid or Monte Carlo sweep of a scenario on Dask",
                    description="Run a scenario many times with parameters varied "
                    "(docs/user-guide.md, 'Sweeps'); one CSV row per run, a figure of the "
                    "error distribution.")
    if sweep is not None:
        _sweep_arguments(sweep)


def _compare_arguments(compare) -> None:
    from puma_cosim.study.compared import QUICK_STOP, QUICK_VARIANTS, VARIANTS as COMPARED

    compare.add_argument("--out", type=Path, default=Path("results/compare"),
                         help="output folder (default: results/compare)")
    compare.add_argument("--quick", action="store_true",
                         help=f"short version: {QUICK_STOP:g} s, only "
                         f"{', '.join(QUICK_VARIANTS)}, no convergence, parameter study or fuzzy "
                         "design (what the tests run)")
    compare.add_argument("--stop", type=positive, help="stop time [s] (default 2, "
                         f"{QUICK_STOP:g} with --quick)")
    compare.add_argument("--step", type=positive, help="communication step [s] (default 1e-4)")
    compare.add_argument("--variants", metavar="NAME,...", help="the controllers to run, "
                         f"comma-separated, of {', '.join(v.key for v in COMPARED)} (named as "
                         "run's --controller and --variant; default: all, or those of --quick)")
    compare.add_argument("--docs", action="store_true",
                         help="also rewrite docs/reproduction.md's tables and its figures")
    compare.set_defaults(command=compare_main)


def _sweep_arguments(sweep) -> None:
    from puma_cosim.study.scenarios import CONTROLLERS, VARIANTS
    from puma_cosim.study.sweep_spec import BUILTIN as BUILTIN_SPECS

    sweep.add_argument("system", metavar="SCENARIO|FILE.ssp", nargs="?",
                       help="built-in scenario name or .ssp file (not with --spec)")
    sweep.add_argument("--spec", metavar="NAME|FILE.toml",
                       help="a sweep specification: a built-in one ("
                       + ", ".join(BUILTIN_SPECS) + ") or a TOML file (docs/user-guide.md, "
                       "'Sweep specifications'); its runs cross scenarios, controllers and "
                       "spreads")
    sweep.add_argument("--docs", action="store_true",
                       help="with --spec monte-carlo: also rewrite docs/reproduction.md's "
                       "Monte Carlo table and figures")
    sweep.add_argument("--controller", choices=tuple(CONTROLLERS),
                       help="controller of a built-in scenario (default: fuzzy)")
    sweep.add_argument("--variant", choices=tuple(VARIANTS), help=variant_help())
    sweep.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default="jacobi")
    sweep.add_argument("--step", type=positive, help="communication step h [s]")
    sweep.add_argument("--stop", type=positive, help="stop time [s]")
    sweep.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                       help="values of inst.var (or step, stop); grids multiply; repeatable")
    sweep.add_argument("--monte-carlo", type=count, default=0, metavar="N",
                       help="N random draws of the --uniform/--normal parameters")
    sweep.add_argument("--uniform", action="append", default=[], metavar="NAME=LO,HI")
    sweep.add_argument("--normal", action="append", default=[], metavar="NAME=MEAN,SD")
    sweep.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    sweep.add_argument("--set", action="append", default=[], metavar="INST.VAR=VALUE",
                       help="start value for every run, repeatable")
    sweep.add_argument("--workers", type=count, default=min(4, os.cpu_count() or 1),
                       help="worker processes of the local Dask cluster")
    sweep.add_argument("--scheduler", metavar="ADDRESS",
                       help="use this Dask scheduler (e.g. tcp://host:8786), no local cluster")
    sweep.add_argument("--out", type=Path, help="output folder (default: results/sweep-NAME)")
    sweep.add_argument("--force", action="store_true",
                       help="replace the results of another sweep in --out")
    sweep.set_defaults(command=sweep_main)


def design_pd(args) -> int:
    """``puma-cosim design-pd``: gains, margins, figures."""
    from puma_cosim.study import pd_design

    writable_folder(args.out)
    text, _ = pd_design.run(args.out, zeta=args.zeta, h=args.step, figures=not args.no_figures)
    print(text)
    print(f"written: {args.out}")
    return EXIT_OK


def design_fuzzy(args) -> int:
    """``puma-cosim design-fuzzy``: the derivation of the calm and extended sets."""
    from puma_cosim.study import fuzzy_design, step_sets

    writable_folder(args.out)
    if args.table:
        path = step_sets.write_table(args.out / "fuzzy_sets.json",
                                     log=lambda m: print(m, file=sys.stderr, flush=True))
        print(f"written: {path}")
        return EXIT_OK
    if args.step is not None:
        try:
            sets = step_sets.derive(args.step, args.algorithm)
        except ValueError as error:
            raise UsageError(str(error)) from None
        text = step_sets.report([sets])
        print(text)
        write_atomic(args.out / f"sets-{args.algorithm}-h{args.step:g}.json",
                     json.dumps(dataclasses.asdict(sets), indent=2) + "\n")
        print(f"written: {args.out}")
        return EXIT_OK
    design = fuzzy_design.design()
    text = fuzzy_design.report(design)
    print(text)
    exact = {"A2_ratio": design.ratio, "scale_max": design.scale_max, "Ki": design.Ki,
             "threshold": design.thresholds}
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        write_atomic(args.out / "report.md", text + "\n")
        write_atomic(args.out / "design.json",
                     json.dumps({**design.rounded(), "exact": exact}, indent=2) + "\n")
    except OSError as error:
        raise UsageError(f"--out {args.out}: {error.strerror or error}") from None
    print(f"written: {args.out}")
    return EXIT_OK


def compare_main(args) -> int:
    """``puma-cosim compare``: the reproduction (optionally rewriting docs/reproduction.md)."""
    from puma_cosim.study import compare

    variants = tuple(v.strip() for v in args.variants.split(",")) if args.variants else None
    if args.docs and args.quick:
        raise UsageError("--docs needs the full comparison, not --quick")
    if args.docs and not compare.DOC.is_file():
        raise UsageError(f"--docs rewrites {compare.DOC}, which only a checkout of the "
                         "repository has (this is an installed package)")
    writable_folder(args.out)
    scenario_fmus()                           # says so when they are to be built
    try:
        result = compare.compare(args.out, quick=args.quick, stop=args.stop, step=args.step,
                                 variants=variants, docs=args.docs,
                                 log=lambda m: print(m, file=sys.stderr))
    except KeyError as error:
        raise UsageError(str(error.args[0])) from error
    for key in ("scenario-a", "scenario-b"):
        print(f"Scenario {key[-1].upper()}\n\n{result['tables'][key]}\n")
    print(f"written: {args.out}/tables.md, {args.out}/compare.json")
    return EXIT_OK


def frontier_main(args) -> int:
    """``puma-cosim frontier``: the calm frontier (2-6 min)."""
    from puma_cosim.study import compare, frontier

    if args.docs and not compare.DOC.is_file():
        raise UsageError(f"--docs rewrites {compare.DOC}, which only a checkout of the "
                         "repository has (this is an installed package)")
    writable_folder(args.out)
    result = frontier.run(args.out, docs=args.docs, log=lambda m: print(m, file=sys.stderr))
    print(result["table"])
    print(f"written: {args.out}/frontier.md, frontier.json, frontier.png")
    return EXIT_OK


def fuzzy_figures(args) -> int:
    """``puma-cosim fuzzy-figures``: the paper's Figures 4 and 5."""
    from puma_cosim.study.fuzzy_figures import write_fuzzy_figures

    writable_folder(args.out)
    for path in write_fuzzy_figures(args.out):
        print(path)
    return EXIT_OK


def sweep_main(args) -> int:
    """``puma-cosim sweep``: a grid or Monte Carlo sweep on Dask."""
    from puma_cosim.study import scenarios
    from puma_cosim.errors import CosimError
    from puma_cosim.study.sweep import check_runs, configuration, plan_sweep, run_sweep

    if args.spec is not None:
        return spec_sweep(args)
    if args.docs:
        raise UsageError("--docs goes with --spec")
    if args.system is None:
        raise UsageError("sweep needs a SCENARIO or FILE.ssp, or --spec")
    name = args.system
    if args.system not in scenarios.SCENARIOS:
        path = system_file(args)
        args.system, name = str(path.resolve()), path.name
    args.controller = args.controller or "fuzzy"
    fixed = parse_set(args.set)
    fmu_dir = scenario_fmus() if args.system in scenarios.SCENARIOS else None
    try:
        runs = plan_sweep(args, fixed)      # before anything is written or started
        check_runs(runs, fmu_dir)
    except CosimError as error:
        raise UsageError(str(error)) from error
    out = args.out or Path("results") / f"sweep-{name}"
    config = configuration(args, name, fixed)
    with lock_out(out), interrupt_on(signal.SIGINT, signal.SIGTERM):  # one sweep per folder
        refuse_other_configuration(out, config, args.force, "sweep.json")
        return run_sweep(args, runs, fmu_dir, fixed, name, out)


SPEC_CONFLICTS = ("controller", "variant", "step", "stop", "grid", "monte_carlo", "uniform",
                  "normal", "set")


def spec_sweep(args) -> int:
    """``puma-cosim sweep --spec NAME|FILE``: the runs a specification file describes."""
    from puma_cosim.errors import CosimError
    from puma_cosim.study import sweep_spec
    from puma_cosim.study.compare import DOC
    from puma_cosim.study.sweep import check_runs

    given = [f"--{k.replace('_', '-')}" for k in SPEC_CONFLICTS if getattr(args, k)]
    if args.system is not None or given:
        raise UsageError("--spec describes the whole sweep: give no "
                         + ("SCENARIO and no " if args.system is not None else "")
                         + ", ".join(given or ["--grid, --set, ..."]))
    if args.docs and not DOC.is_file():
        raise UsageError(f"--docs rewrites {DOC}, which only a checkout of the repository "
                         "has (this is an installed package)")
    fmu_dir = scenario_fmus()
    try:
        spec = sweep_spec.load(args.spec)
        runs = sweep_spec.plan(spec, fmu_dir)        # before anything is written or started
        check_runs(runs, fmu_dir)
    except CosimError as error:
        raise UsageError(str(error)) from error
    out = args.out or Path("results") / f"sweep-{Path(spec.path).stem}"
    config = {"spec": spec.as_dict()}
    with lock_out(out), interrupt_on(signal.SIGINT, signal.SIGTERM):
        refuse_other_configuration(out, config, args.force, "sweep.json")
        return sweep_spec.run(args, spec, runs, fmu_dir, out, docs=args.docs)
