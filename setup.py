"""The compiled model code of the installed package (docs/performance.md).

Everything else is declared in pyproject.toml. The modules listed as ``COMPILED`` in
``cosim/building/model_code.py`` are compiled by Cython from their plain-Python sources
into extension modules beside them (in the wheel, and in place for ``pip install -e``),
with the flags of that module (no FMA contraction, no fast-math), and recorded with
their sources' digests (``components/extension_check.py``). Without Cython or a C
compiler the package installs as plain Python, with a warning.
"""
import ast
import importlib.util
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).parent
MODEL_CODE = HERE / "cosim" / "building" / "model_code.py"


def _constant(name: str):
    for node in ast.parse(MODEL_CODE.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets
                                             if isinstance(t, ast.Name)] == [name]:
            return ast.literal_eval(node.value)
    raise LookupError(name)


def _extension_check():
    spec = importlib.util.spec_from_file_location(
        "extension_check", HERE / "components" / "extension_check.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


COMPILED, CFLAGS, DIRECTIVES = _constant("COMPILED"), _constant("CFLAGS"), _constant("DIRECTIVES")


class OptionalBuildExt(build_ext):
    """Build the model code's extensions, or warn and leave the package plain Python."""

    def run(self):
        try:
            super().run()
        except Exception as error:            # no compiler: the sources are the fallback
            self.warn(f"the model code stays plain Python: {error}")
            return
        if not self.extensions:
            return
        folder = Path(self.get_ext_fullpath(self.extensions[0].name)).parent
        _extension_check().write_record(folder, [ext.name.rsplit(".", 1)[1]
                                                 for ext in self.extensions],
                                        HERE / "components")

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as error:
            self.warn(f"{ext.name} stays plain Python: {error}")


def extensions() -> list:
    try:
        from Cython.Build import cythonize
    except ImportError:
        print("warning: Cython is not installed: the model code stays plain Python")
        return []
    flags = [f for f in CFLAGS if f != "-fPIC"] + ["-g0"]      # after Python's own -g
    modules = [Extension(f"puma_cosim.components.{name}", [f"components/{name}.py"],
                         extra_compile_args=flags) for name in COMPILED]
    return cythonize(modules, language_level=3, quiet=True, build_dir="build/cython",
                     compiler_directives=DIRECTIVES)


setup(ext_modules=extensions(), cmdclass={"build_ext": OptionalBuildExt})
