"""The layout is the architecture: who may import whom, and documented public names.

Layers, lowest first (docs/architecture.md), by folder (installed as ``puma_cosim.*``)::

    components       the model library: only itself, relatively (it travels inside the FMUs)
    fmu_src          the slaves: components, pythonfmu and the shared FMI rules, as the FMU
                     ships them (no puma_cosim import)
    cosim/master     the generic master: nothing of components, the study or the CLI
    cosim/building   FMU building: the master's rules, not the study or the CLI
    cosim/study      the paper's study: anything below, not the CLI
    cosim/cli        the command line: anything
"""
import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = {   # package folder -> module prefixes its code must not import
    "components": ("puma_cosim", "fmpy", "pythonfmu"),
    "fmu_src": ("puma_cosim", "fmpy"),
    "cosim/master": ("puma_cosim.components", "puma_cosim.fmu_src", "puma_cosim.study",
                     "puma_cosim.cli", "puma_cosim.building"),
    "cosim/building": ("puma_cosim.study", "puma_cosim.cli"),
    "cosim/study": ("puma_cosim.cli",),
}


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every import in ``path`` (relative ones resolved)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts[:-1])
    package = ".".join(["puma_cosim", *parts[1:]] if parts[:1] == ["cosim"] else parts)
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[:len(package.split(".")) - node.level + 1] \
                if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            found += [(node.lineno, module)]
            found += [(node.lineno, f"{module}.{a.name}") for a in node.names]
    return found


@pytest.mark.parametrize("folder", sorted(FORBIDDEN))
def test_imports_go_down_the_layers_only(folder):
    bad = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        for line, module in imports(path):
            if any(module == f or module.startswith(f + ".") for f in FORBIDDEN[folder]):
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {module}")
    assert not bad, "\n".join(bad)


def test_the_check_can_fail(tmp_path, monkeypatch):
    """A master module importing the study is caught."""
    fake = ROOT / "cosim" / "master" / "_layer_probe.py"
    fake.write_text("from puma_cosim.study import scenarios\n")
    try:
        with pytest.raises(AssertionError, match="_layer_probe.py:1: imports puma_cosim.study"):
            test_imports_go_down_the_layers_only("cosim/master")
    finally:
        fake.unlink()


def public_objects(package: str):
    """Every public module, class and function of ``package`` and its sub-modules."""
    pkg = importlib.import_module(package)
    modules = [pkg] + [importlib.import_module(m.name) for m in
                       pkgutil.walk_packages(pkg.__path__, package + ".")
                       if not m.name.endswith("__main__")]
    for module in modules:
        yield module.__name__, module
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
                continue
            if inspect.isclass(obj) or inspect.isfunction(obj):
                yield f"{module.__name__}.{name}", obj
                if inspect.isclass(obj):
                    for attr, member in vars(obj).items():
                        if inspect.isfunction(member) and not attr.startswith("_"):
                            yield f"{module.__name__}.{name}.{attr}", member


@pytest.mark.parametrize("package", ["puma_cosim.master", "puma_cosim.building", "puma_cosim.study",
                                     "puma_cosim.cli", "puma_cosim.components"])
def test_every_public_name_has_a_docstring(package):
    missing = [name for name, obj in public_objects(package)
               if not (inspect.getdoc(obj) or "").strip()]
    assert not missing, "no docstring: " + ", ".join(missing)
