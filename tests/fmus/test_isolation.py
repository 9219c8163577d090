"""Several FMUs in one interpreter: what one FMU ships never shadows another's, nor the host's.

pythonfmu puts every FMU's ``resources/`` first on the host's ``sys.path`` and the
module cache is shared, so ``puma_cosim.building.builder`` vendors each FMU's helpers under a unique
package (``pumacosim_<model>_<digest>``) and the native shim drops modules of another
extraction of the same FMU before each fmi2Instantiate (docs/native-hosts.md).
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from puma_cosim.building import BuildError
from puma_cosim.building.builder import build_isolated_fmu, rewrite_imports
from puma_cosim.building.shim import runtime_module
from puma_cosim.study.scenarios import start_angles

HERE = Path(__file__).parents[1]

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="linux64 shim")


def run_python(code: str, cwd: Path, path: list[str] = ()) -> str:
    """Run ``code`` in a fresh interpreter with ``path`` put first on its sys.path; its stdout."""
    prelude = f"import sys; sys.path[:0] = {list(map(str, path))!r}\n"
    proc = subprocess.run([sys.executable, "-c", prelude + textwrap.dedent(code)],
                          capture_output=True, text=True, timeout=300, cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def fake_host_packages(root: Path) -> Path:
    """A folder with ``components``, ``slave_support``, ``controller_support`` that raise on import."""
    (root / "components").mkdir(parents=True)
    for module in (root / "components" / "__init__.py", root / "slave_support.py",
                   root / "controller_support.py"):
        module.write_text(f"raise ImportError('the host\\'s {module.stem} must not be imported by an FMU')\n")
    return root


# ---------------------------------------------------------------- vendoring at build time

def test_rewrite_imports_moves_vendored_modules_into_the_package():
    source = textwrap.dedent("""\
        import math
        from components import plant
        from components.params import (DHParams,
                                       PlantParams)
        import slave_support as ss
        import slave_support
        from componentsx import y
        def f():
            from slave_support import declare
    """)
    out = rewrite_imports(source, ["components", "slave_support"], "pkg_1")
    assert out == textwrap.dedent("""\
        import math
        from pkg_1.components import plant
        from pkg_1.components.params import (DHParams,
                                       PlantParams)
        from pkg_1 import slave_support as ss
        from pkg_1 import slave_support
        from componentsx import y
        def f():
            from pkg_1.slave_support import declare
    """)
    with pytest.raises(BuildError, match="write 'from components import"):
        rewrite_imports("import components.plant\n", ["components"], "pkg_1")


def test_project_fmus_ship_only_uniquely_named_modules(project_fmus):
    packages = set()
    for model, fmu in project_fmus.items():
        with zipfile.ZipFile(fmu) as z:
            top = {Path(n).parts[1] for n in z.namelist() if n.startswith("resources/")}
            script = z.read("resources/slavemodule.txt").decode().strip()
        vendored = {t for t in top if t.startswith(f"pumacosim_{model.lower()}_")}
        assert len(vendored) == 1, top
        assert top == vendored | {f"{script}.py", "slavemodule.txt", "native_shim.json", "pythonfmu",
                                  "__pycache__", f"{runtime_module()}.py"}
        assert script.endswith(next(iter(vendored)).rsplit("_", 1)[1])
        packages |= vendored
    assert len(packages) == 4


# ---------------------------------------------------- two variants of a helper, one process

@pytest.fixture(scope="module")
def reader_variants(tmp_path_factory) -> dict[float, Path]:
    """The Reader FMU built twice, shipping a ``helper`` with CONSTANT 1.5 and 2.5."""
    fmus = {}
    for constant in (1.5, 2.5):
        d = tmp_path_factory.mktemp(f"reader_{constant}")
        (d / "helper.py").write_text(f"CONSTANT = {constant!r}\n")
        fmus[constant] = build_isolated_fmu(HERE / "isolation_fmus" / "reader.py", [d / "helper.py"],
                                            "Reader", d / "out" / "Reader.fmu")
    return fmus


def test_two_variants_of_a_helper_in_one_process_each_see_their_own(reader_variants, tmp_path):
    host = tmp_path / "host"
    host.mkdir()
    (host / "helper.py").write_text("CONSTANT = 99.0\n")     # the host's own module of that name
    out = run_python(f"""
        import helper, fmpy
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        paths = {[str(reader_variants[c]) for c in (1.5, 2.5, 1.5)]!r}
        # one after the other, each in its own temporary extraction (deleted afterwards)
        values = [float(fmpy.simulate_fmu(p, stop_time=0.2, step_size=0.1)["value"][-1]) for p in paths]
        # all alive at once
        slaves = []
        for k, p in enumerate(paths):
            md = read_model_description(p)
            s = FMU2Slave(guid=md.guid, unzipDirectory=extract(p), modelIdentifier="Reader",
                          instanceName=f"r{{k}}")
            s.instantiate(); s.setupExperiment(startTime=0.0)
            s.enterInitializationMode(); s.exitInitializationMode()
            slaves.append(s)
        for s in slaves:
            s.doStep(0.0, 0.1)
        values += [s.getReal([0])[0] for s in slaves]
        import helper as again
        print(values, helper.CONSTANT, again is sys.modules["helper"])
    """, tmp_path, [host])
    assert out.split("\n")[-2] == "[1.5, 2.5, 1.5, 1.5, 2.5, 1.5] 99.0 True"


def test_variants_differ_in_package_name(reader_variants):
    names = set()
    for fmu in reader_variants.values():
        with zipfile.ZipFile(fmu) as z:
            names |= {Path(n).parts[1] for n in z.namelist() if n.startswith("resources/pumacosim_")}
    assert len(names) == 2


# ---------------------------------------------- the project's FMUs, many in one interpreter

DRIVER = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

def run(jobs, h, n):
    '''Instantiate every job (own extraction each), then step all in lockstep.'''
    slaves = []
    for k, (fmu, settings, ramps) in enumerate(jobs):
        md = read_model_description(fmu)
        var = {v.name: v for v in md.modelVariables}
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), instanceName=f"i{k}",
                      modelIdentifier=md.coSimulation.modelIdentifier)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        for name, value in settings.items():
            if var[name].type == "Integer":
                s.setInteger([var[name].valueReference], [int(value)])
            else:
                s.setReal([var[name].valueReference], [value])
        s.exitInitializationMode()
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
        slaves.append((s, var, settings, ramps, outs, []))
    for i in range(n):
        t = i * h
        for s, var, settings, ramps, outs, rows in slaves:
            for name, rate in ramps.items():
                s.setReal([var[name].valueReference], [settings.get(name, 0.0) + rate * t])
            s.doStep(t, h)
            rows.append(" ".join("%.17g" % x for x in s.getReal(outs)))
    for s, *_ in slaves:
        s.terminate()
        s.freeInstance()
    return [rows for *_, rows in slaves]

print(json.dumps(run(json.loads(sys.argv[1]), 1e-3, 30)))
"""


def _jobs(project_fmus) -> list:
    q0 = list(start_angles())
    measured = {"pos[1]": 0.0097, "pos[2]": 0.15, "pos[3]": 0.42, "q[1]": q0[0], "q[2]": q0[1],
                "q[3]": q0[2], "pos_ref[1]": 0.0105, "pos_ref[2]": 0.1496, "pos_ref[3]": 0.4207}
    plant, fuzzy = str(project_fmus["PumaPlant"]), str(project_fmus["FuzzyController"])
    return [
        [plant, {"v[2]": 5.0, "q_start[2]": 0.5}, {"v[1]": 30.0}],
        [plant, {"v[1]": -3.0, "substeps": 3, "La[2]": 0.01}, {"tau_ext[3]": 2.0}],
        [fuzzy, {**measured, "rate": 40.0, "threshold[1]": 0.3, "threshold[2]": 0.3,
                 "threshold[3]": 0.3}, {"pos[2]": 0.01}],
        [fuzzy, {**measured, "A0": 20.0, "Ku": 4.0, "d3": 0.2}, {"pos[1]": -0.02}],
        [str(project_fmus["PDController"]), {**measured, "Kp[2]": 500.0}, {"pos[3]": 0.01}],
        [str(project_fmus["CircleTrajectory"]), {"radius": 0.1, "dist_amplitude": 0.001,
                                                 "dist_start": 0.01}, {}],
    ]


def _drive(tmp_path: Path, jobs: list, path: list = ()) -> list[list[str]]:
    script = tmp_path / "driver.py"
    script.write_text(DRIVER)
    prelude = f"import sys; sys.path[:0] = {list(map(str, path))!r}\n"
    proc = subprocess.run([sys.executable, "-c", prelude + script.read_text(), json.dumps(jobs)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def test_many_instances_in_one_process_equal_separate_processes(project_fmus, tmp_path):
    jobs = _jobs(project_fmus)
    together = _drive(tmp_path, jobs)
    alone = [_drive(tmp_path, [job])[0] for job in jobs]
    assert together == alone
    assert together[0] != together[1] and together[2] != together[3]   # the instances differ
    assert all(len(set(rows)) > 1 for rows in together)                # and their outputs move


def test_fmus_ignore_host_packages_of_the_same_name(project_fmus, tmp_path):
    """A host whose sys.path has a ``components`` (etc.) that raises on import."""
    fake = fake_host_packages(tmp_path / "fake")
    jobs = _jobs(project_fmus)
    assert _drive(tmp_path, jobs, [fake]) == _drive(tmp_path, jobs)


def test_in_this_process_fmus_use_their_own_components(project_fmus, tmp_path):
    """Here the package's ``puma_cosim.components`` is imported; the FMU must not use it."""
    from puma_cosim import components

    from fmu_driver import Instance

    fmu = Instance(project_fmus["PumaPlant"]).start({"v[2]": 5.0})
    try:
        fmu.slave.doStep(0.0, 1e-3)
        used = {name: getattr(module, "__file__", "") for name, module in sys.modules.items()
                if name.endswith("components.plant")}
    finally:
        fmu.close()
    assert sys.modules["puma_cosim.components"] is components
    assert any(name.startswith("pumacosim_pumaplant_") for name in used), used


def test_building_after_running_the_same_fmu_in_this_process(project_fmus, tmp_path):
    """simulate_fmu deletes its extraction; a later build (same sources) must not reuse those
    modules (the builder instantiates the slave, which reads its rule table from disk)."""
    import fmpy

    from puma_cosim.building.builder import build_fmu

    fmpy.simulate_fmu(str(project_fmus["FuzzyController"]), stop_time=2e-3, step_size=1e-3)
    rebuilt = build_fmu("FuzzyController", tmp_path)
    result = fmpy.simulate_fmu(str(rebuilt), stop_time=2e-3, step_size=1e-3, output_interval=1e-3)
    assert len(result) == 3 and result["time"][-1] == pytest.approx(2e-3)


def test_shipped_pythonfmu_loads_its_builder_only_on_use(project_fmus, tmp_path):
    """The FMUs' copy of pythonfmu offers the same names without importing the builder."""
    with zipfile.ZipFile(project_fmus["PumaPlant"]) as z:
        z.extractall(tmp_path, [n for n in z.namelist() if n.startswith("resources/pythonfmu/")])
    out = run_python("import sys, pythonfmu\n"
                     f"print(pythonfmu.__file__.startswith({str(tmp_path)!r}))\n"
                     "print('pythonfmu.builder' in sys.modules, pythonfmu.Fmi2Slave.__name__)\n"
                     "print(pythonfmu.FmuBuilder.__name__, 'pythonfmu.builder' in sys.modules)\n",
                     cwd=tmp_path, path=[str(tmp_path / "resources")])
    assert out.split() == ["True", "False", "Fmi2Slave", "FmuBuilder", "True"]
