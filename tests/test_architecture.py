"""The layout is the architecture: who may import whom, and documented public names.

Layers, lowest first (docs/architecture.md), by folder (installed as ``puma_cosim.*``)::

    components       the model library: only itself, relatively (it travels inside the FMUs)
    fmu_src          the slaves: components, pythonfmu and the shared FMI rules, as the FMU
                     ships them (no puma_cosim import)
    cosim/master     the generic master: nothing of components, the study or the CLI
    cosim/building   FMU building: the master's rules, not the study or the CLI
    cosim/study      the paper's study: anything below, not the CLI
    cosim/cli        the command line: anything
    cosim/launch.py  the ``puma-cosim`` script, above the command line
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


def error_table() -> dict[str, tuple[list[str], str]]:
    """``{class: (bases, module)}`` from the table of ``puma_cosim.errors``."""
    import re

    import puma_cosim.errors

    lines = puma_cosim.errors.__doc__.splitlines()
    rules = [i for i, line in enumerate(lines) if line.startswith("====")]
    table = {}
    for line in lines[rules[1] + 1:rules[2]]:
        name, bases, _, module = re.split(r"\s{2,}", line.strip())
        table[name.strip("`")] = ([b.strip() for b in bases.split(",")],
                                  "puma_cosim." + module.strip("`"))
    return table


def exception_classes():
    """``{name: class}`` of every exception class the package defines, private ones too
    (every module, the model library's included; fmu_src's: the test below)."""
    found = {}
    for package in ("puma_cosim", "puma_cosim.components"):
        for name, module in public_objects(package):
            if not inspect.ismodule(module):
                continue
            for obj in vars(module).values():
                if inspect.isclass(obj) and issubclass(obj, BaseException) \
                        and obj.__module__ == name:
                    found[obj.__name__] = obj
    return found


def test_the_error_table_names_every_exception_class_with_its_bases_and_module():
    table, classes = error_table(), exception_classes()
    assert sorted(table) == sorted(classes), "puma_cosim/errors.py's table differs"
    for name, cls in classes.items():
        assert table[name] == ([b.__name__ for b in cls.__bases__], cls.__module__), name


def test_the_slave_scripts_define_no_exception_class():
    """fmu_src cannot be imported here (its modules import what their FMU ships beside
    them), so its classes are read from the source: none derives from an exception."""
    bad = [f"{path.name}:{node.lineno}: {node.name}"
           for path in sorted((ROOT / "fmu_src").glob("*.py"))
           for node in ast.walk(ast.parse(path.read_text()))
           if isinstance(node, ast.ClassDef) and any(
               getattr(b, "id", getattr(b, "attr", "")).endswith(("Error", "Exception"))
               for b in node.bases)]
    assert not bad, "add them to puma_cosim/errors.py's table: " + ", ".join(bad)
