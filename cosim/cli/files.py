"""``puma-cosim build`` and ``puma-cosim validate``: FMUs and SSP files for other tools."""
from __future__ import annotations

from pathlib import Path

from puma_cosim.cli.common import EXIT_OK, EXIT_USAGE, UsageError, writable_folder


def add_parsers(sub) -> None:
    """The ``build`` and ``validate`` sub-commands (``sub``: :class:`common.Commands`)."""
    build = sub.add("build", help="build the FMUs and the scenario SSP files")
    if build is not None:
        build.add_argument("--out", type=Path, default=Path("fmus"),
                           help="folder (default: fmus)")
        build.add_argument("--python", choices=("stdlib", "traced"), default="stdlib",
                           help="the Python each FMU carries: the whole stdlib (default), or "
                                "only the modules its slave imported in a trace (3.5 MB instead "
                                "of 8.5 MB per FMU)")
        build.add_argument("--fmi-version", type=int, choices=(2, 3), default=2,
                           help="the FMUs as FMI 2.0 (default) or FMI 3.0 Co-Simulation FMUs; "
                                "the SSP files use them either way")
        build.add_argument("--model-code", choices=("compiled", "python"), default="compiled",
                           help="the model's hot paths compiled ahead of time with Cython "
                                "(default; the same samples, about 5x faster per step) or plain "
                                "Python only")
        build.set_defaults(command=build_main)
    validate = sub.add("validate", help="check an SSP file and report every problem")
    if validate is not None:
        validate.add_argument("file", type=Path, metavar="FILE.ssp")
        validate.set_defaults(command=validate_main)


def build_main(args) -> int:
    """``puma-cosim build``: the FMUs and one SSP file per scenario into ``--out``."""
    from puma_cosim.building.builder import build_all
    from puma_cosim.master.ssp import write_ssp
    from puma_cosim.study import scenarios

    writable_folder(args.out)
    for path in build_all(args.out, python=args.python, fmi_version=args.fmi_version,
                          model_code=args.model_code).values():
        print(path)
    for name in scenarios.SCENARIOS:
        system = scenarios.system(scenarios.scenario(name), args.out)
        print(write_ssp(system, args.out / f"{name}.ssp"))
    return EXIT_OK


def validate_main(args) -> int:
    """``puma-cosim validate``: every problem of an SSP file; exit 2 if one is an error."""
    from puma_cosim.errors import CosimError
    from puma_cosim.master.ssp import read_ssp
    from puma_cosim.master.validate import ERROR, validate

    if not args.file.is_file():
        raise UsageError(f"{args.file}: no such file")
    try:
        problems = validate(read_ssp(args.file))
    except CosimError as error:
        raise UsageError(str(error)) from error
    for problem in problems:
        print(problem)
    errors = sum(p.severity == ERROR for p in problems)
    print(f"{args.file}: {errors} error(s), {len(problems) - errors} warning(s)")
    return EXIT_USAGE if errors else EXIT_OK
