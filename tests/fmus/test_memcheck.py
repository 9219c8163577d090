"""The native FMI layer under valgrind memcheck: no invalid read, write or free in it.

``tests/c_host/fmi2_calls.c`` (no Python in the process: the layer loads the Python the
FMU carries, docs/native-hosts.md) drives the project's FMUs under ``valgrind
--tool=memcheck`` in two modes:

* **normal** use (:func:`normal_calls`): instantiate, set inputs and parameters in the
  initialization mode, a few doSteps, gets, fmi2GetFMUstate / fmi2SetFMUstate /
  fmi2SerializedFMUstateSize / fmi2SerializeFMUstate / fmi2DeSerializeFMUstate /
  fmi2FreeFMUstate, terminate, free; in-process and with the slave in a child process
  (``PUMA_COSIM_FMU_PROCESS=child``, the ``<id>-slave`` executable traced too);
* **misuse** (:func:`misuse_calls`): an FMUstate after fmi2FreeFMUstate, one of another
  instance (alive, then freed), a component that never was one (a local buffer of the
  host), fmi2DoStep on a freed instance and fmi2FreeInstance of it a second time. Each
  must be answered with fmi2Error (fmi2FreeInstance: ignored) and a message, without a
  crash and without the layer reading through the pointer.

The pass criterion: no InvalidRead / InvalidWrite / InvalidFree / MismatchedFree /
InvalidJump of which a stack (the access's, or the free'd-at / alloc'd-at one: an -O2
layer tail-calls free, so a double free may show only the host's frame) has a frame in
the layer, the FMU's ``<id>.so`` or its ``<id>-slave``. What has no frame there (ld.so,
CPython, libc) is ignored. ``PYTHONMALLOC=malloc`` is set, but the carried Python is an
isolated interpreter (PyPreConfig isolated: the environment is not read), so CPython
keeps pymalloc and memcheck does not see into its arenas: these tests check the layer's
own memory, not the slaves' objects.

Only addressability is tracked (``--undef-value-errors=no``: a quarter faster). Runtime,
measured on 2 shared cores: 5.5-6.5 s for a normal run in-process, 7.5-9 s with a child,
7-8.5 s for a misuse run (two instances): 4 FMUs x 3 modes would take about 100 s, so the
misuse mode runs on all four FMUs and the normal modes on two, the plant (with an
Integer parameter) and the fuzzy controller (the largest slave): about 60 s for the module.
"""
from __future__ import annotations

import glob
import os
import re
import shlex
import shutil
import sys
from pathlib import Path
from xml.etree import ElementTree

import pytest
from c_host import compile_c_host
from test_hosts import SETTINGS, run_calls, unzip

pytestmark = [
    pytest.mark.skipif(not sys.platform.startswith("linux") or shutil.which("gcc") is None,
                       reason="linux64 layer; needs gcc"),
    pytest.mark.skipif(shutil.which("valgrind") is None,
                       reason="valgrind is not installed (apt-get install valgrind; .ci/run installs it)"),
]

H, N_STEPS = 1e-3, 3
ERROR_EXIT = 97           # valgrind's exit status when it saw an error (leaks do not count)
BAD_KINDS = ("InvalidRead", "InvalidWrite", "InvalidFree", "MismatchedFree", "InvalidJump")
NORMAL_MODELS = ("PumaPlant", "FuzzyController")


@pytest.fixture(scope="module")
def calls_host(tmp_path_factory) -> Path:
    return compile_c_host("fmi2_calls", tmp_path_factory.mktemp("memcheck_host") / "fmi2_calls", "-g")


def under_memcheck(host: Path, xml_dir: Path) -> Path:
    """An executable running ``host`` under memcheck (children too), one XML file per
    process in ``xml_dir`` (for run_calls, which takes a host executable)."""
    argv = ["valgrind", "--tool=memcheck", "--undef-value-errors=no",   # addressability only: faster
            f"--error-exitcode={ERROR_EXIT}", "--leak-check=no", "--errors-for-leak-kinds=none",
            "--trace-children=yes", "--child-silent-after-fork=yes", "--num-callers=40", "--xml=yes",
            f"--xml-file={xml_dir}/vg.%p.xml", str(host)]
    script = xml_dir / "memcheck-host"
    script.write_text("#!/bin/sh\nexec " + " ".join(map(shlex.quote, argv)) + ' "$@"\n')
    script.chmod(0o755)
    return script


def _stacks(error) -> list[tuple[str, list[tuple[str, str, str]]]]:
    """[(title, [(function, object, file:line)])]: the access's stack, then the auxiliary ones."""
    titles = [error.findtext("what") or error.findtext("xwhat/text") or ""]
    titles += [a.text or "" for a in error.findall("auxwhat")] + [
        a.findtext("text") or "" for a in error.findall("xauxwhat")]
    out = []
    for k, stack in enumerate(error.findall("stack")):
        frames = [(f.findtext("fn") or "???", f.findtext("obj") or "?",
                   f"{f.findtext('file')}:{f.findtext('line')}" if f.findtext("file") else "")
                  for f in stack.findall("frame")]
        out.append((titles[k] if k < len(titles) else "", frames))
    return out


def valgrind_errors(xml_dir: Path) -> list[dict]:
    """Every error memcheck reported, of every process (``vg.<pid>.xml``; a file cut short,
    e.g. of a killed child, is read up to its last complete error)."""
    errors = []
    for path in sorted(glob.glob(str(xml_dir / "vg.*.xml"))):
        text = Path(path).read_text(errors="replace")
        try:
            root = ElementTree.fromstring(text)
        except ElementTree.ParseError:
            complete = re.findall(r"<error>.*?</error>", text, flags=re.S)
            root = ElementTree.fromstring("<valgrindoutput>" + "".join(complete) + "</valgrindoutput>")
        for e in root.iter("error"):
            errors.append({"pid": Path(path).stem.split(".")[-1], "kind": e.findtext("kind"),
                           "stacks": _stacks(e)})
    return errors


def in_layer(errors: list[dict], unzipped: Path, mid: str) -> list[dict]:
    """The invalid accesses and frees that have a frame in the FMU's layer or its child,
    each with ``where``: the layer's innermost function on the access's stack (or the
    host's function and the layer's that allocated or freed the block)."""
    ours = {os.path.realpath(unzipped / "binaries" / "linux64" / name) for name in (f"{mid}.so", f"{mid}-slave")}
    found = []
    for e in errors:
        stacks = [[fn for fn, obj, _ in stack if os.path.realpath(obj) in ours] for _, stack in e["stacks"]]
        if e["kind"] not in BAD_KINDS or not any(stacks):
            continue
        if stacks[0]:
            where = stacks[0][0]
        else:
            host = next((fn for fn, obj, _ in e["stacks"][0][1] if "valgrind" not in obj), "?")
            where = f"{host} (a block of {next(s[0] for s in stacks if s)})"
        found.append({**e, "where": where})
    return found


def describe(errors: list[dict], limit: int = 12) -> str:
    """The errors' stacks, as memcheck tells them (the first ``limit`` of them)."""
    lines = []
    for e in errors[:limit]:
        for k, (title, frames) in enumerate(e["stacks"]):
            lines.append(f"{e['kind']} (pid {e['pid']}): {title}" if k == 0 else f"  {title}")
            lines += [f"      {fn} ({os.path.basename(obj)}{' ' + where if where else ''})"
                      for fn, obj, where in frames[:8]]
    if len(errors) > limit:
        lines.append(f"... and {len(errors) - limit} more")
    return "\n".join(lines)


def summary(errors: list[dict]) -> str:
    """'InvalidRead in fmi2DoStep x2, ...': how many of each kind in which function of the layer."""
    from collections import Counter

    counts = Counter((e["kind"], e["where"]) for e in errors)
    return ", ".join(f"{kind} in {where} x{n}" for (kind, where), n in counts.most_common())


def fail_on(ours: list[dict]) -> None:
    if ours:
        pytest.fail(f"{len(ours)} invalid accesses or frees in the layer ({summary(ours)}):\n{describe(ours)}",
                    pytrace=False)


# ------------------------------------------------------------------ the call sequences

def _variables(md) -> dict:
    return {v.name: v for v in md.modelVariables}


def _set(var, name: str, value) -> str:
    v = var[name]
    return f"setinteger:{v.valueReference}:{int(value)}" if v.type == "Integer" else \
        f"setreal:{v.valueReference}:{float(value)!r}"


def _gets(md) -> list[str]:
    return [f"get{'integer' if v.type == 'Integer' else 'real'}:{v.valueReference}" for v in md.modelVariables
            if v.causality == "output" and v.type in ("Real", "Integer")] + [
        f"getinteger:{v.valueReference}" for v in md.modelVariables
        if v.causality == "parameter" and v.type == "Integer"]


def _step(k: int) -> str:
    return f"step:{k * H!r}:{H!r}"


def normal_calls(md, model: str) -> list[str]:
    """A normal run: the settings of test_hosts.SETTINGS in the initialization mode, steps,
    gets, every FMUstate function (the step from N_STEPS done three times: after a save,
    after restoring it, after restoring its serialized copy), terminate, free."""
    var, gets = _variables(md), _gets(md)
    calls = ["setup:0", "enter", *(_set(var, n, v) for n, v in SETTINGS[model].items()), "exit"]
    calls += [_step(k) for k in range(N_STEPS)] + gets
    calls += ["getstate:0", _step(N_STEPS), *gets, "setstate:0", _step(N_STEPS), *gets]
    calls += ["statesize:0", "roundtrip:0:1", "setstate:1", _step(N_STEPS), *gets]
    calls += ["getstate:0", "freestate:0", "freestate:1", "terminate", "free"]  # getstate:0 replaces slot 0
    return calls


#: the misuse mode: (call, expected status, the function that must say on stderr that the
#: component is not an instance); "use:..." switches the component (the host prints it)
MISUSE = [
    ("setup:0", "OK", None), ("enter", "OK", None), ("exit", "OK", None), (_step(0), "OK", None),
    ("getstate:0", "OK", None), ("freestate-keep:0", "OK", None),  # slot 0 keeps the freed FMUstate
    ("setstate:0", "Error", None), ("statesize:0", "Error", None),  # an FMUstate after fmi2FreeFMUstate
    ("instantiate:1", "OK", None), ("use:1", None, None), ("setup:0", "OK", None), ("enter", "OK", None),
    ("exit", "OK", None), ("getstate:1", "OK", None), ("use:0", None, None),
    ("setstate:1", "Error", None), ("statesize:1", "Error", None),  # an FMUstate of another instance
    ("use:1", None, None), ("free", "done", None), ("use:0", None, None),
    ("setstate:1", "Error", None),                                 # ... of a freed instance
    ("use:foreign", None, None),                                   # never a component
    (_step(0), "Error", "fmi2DoStep"), ("free", "done", "fmi2FreeInstance"),
    ("use:0", None, None), ("free", "done", None),                 # a freed component, freed again
    (_step(1), "Error", "fmi2DoStep"), ("free", "done", "fmi2FreeInstance"),
]


def misuse_calls() -> list[str]:
    return [call for call, _, _ in MISUSE]


def check_normal(proc, results, md) -> None:
    """Every call answered fmi2OK, nothing logged, the restored states step alike."""
    assert proc.returncode in (0, ERROR_EXIT) and proc.stdout.rstrip().endswith("done"), (proc.stdout[-3000:],
                                                                                         proc.stderr[-3000:])
    bad = [(call, status, logs) for call, status, logs in results if status.split()[0] not in ("OK", "done")]
    assert not bad, bad
    logged = [ln for _, _, logs in results for ln in logs]
    assert not logged, logged
    n = len(_gets(md))
    values = [status.split()[1] for call, status, _ in results if call.startswith("get") and "state" not in call]
    rows = [values[k:k + n] for k in range(0, len(values), n)]
    assert len(rows) == 4 and rows[1] == rows[2] == rows[3], rows   # the same step from the same state


def check_misuse(proc, results) -> None:
    """The expected statuses, a message for each refusal, one on stderr for each call with
    a component that is not an instance."""
    assert proc.returncode in (0, ERROR_EXIT) and proc.stdout.rstrip().endswith("done"), (proc.stdout[-3000:],
                                                                                         proc.stderr[-3000:])
    got = results[1:]
    assert [c for c, _, _ in got] == misuse_calls()
    errs, component = proc.stderr.splitlines(), None
    for (call, status, logs), (_, expected, on_stderr) in zip(got, MISUSE):
        if expected is None:
            component = status             # "use:...": the component's address (%p)
            continue
        assert status.split()[0] == expected, (call, status, logs)
        if expected == "Error" and call.startswith(("setstate", "statesize")):
            func = "fmi2SetFMUstate" if call.startswith("setstate") else "fmi2SerializedFMUstateSize"
            assert any(f"{func} refused with fmi2Error" in ln and "FMUstate" in ln for ln in logs), (call, logs)
        if on_stderr:
            assert not logs, (call, component, logs)   # not an instance: there is no logger to use
            assert any(on_stderr in ln and component in ln for ln in errs), (
                f"no message on stderr for {call} ({on_stderr}) with component {component}:\n"
                f"{proc.stderr[-3000:]}")


# ------------------------------------------------------------------ the tests

def run_memcheck(calls_host, project_fmus, tmp_path, model, calls, place, monkeypatch):
    unzipped, md, _ = unzip(project_fmus[model], tmp_path / "u")
    xml_dir = tmp_path / "vg"
    xml_dir.mkdir()
    monkeypatch.setenv("PYTHONMALLOC", "malloc")
    monkeypatch.setenv("PUMA_COSIM_FMU_PROCESS", place)
    proc, results, _ = run_calls(under_memcheck(calls_host, xml_dir), unzipped, md, calls(md))
    assert glob.glob(str(xml_dir / "vg.*.xml")), ("valgrind wrote no report", proc.stderr[-3000:])
    errors = valgrind_errors(xml_dir)
    return proc, results, md, errors, in_layer(errors, unzipped, md.coSimulation.modelIdentifier)


@pytest.mark.parametrize("place", ["in-process", "child"])
@pytest.mark.parametrize("model", NORMAL_MODELS)
def test_normal_use_has_no_invalid_access_in_the_layer(calls_host, project_fmus, tmp_path, model, place,
                                                      monkeypatch):
    proc, results, md, _, ours = run_memcheck(calls_host, project_fmus, tmp_path, model,
                                              lambda md: normal_calls(md, model), place, monkeypatch)
    fail_on(ours)
    if place == "child":     # the child ran under memcheck too
        assert len(glob.glob(str(tmp_path / "vg" / "vg.*.xml"))) == 2
    check_normal(proc, results, md)


@pytest.mark.parametrize("model", list(SETTINGS))
def test_misuse_is_refused_without_reading_freed_or_foreign_memory(calls_host, project_fmus, tmp_path, model,
                                                                    monkeypatch):
    proc, results, md, _, ours = run_memcheck(calls_host, project_fmus, tmp_path, model,
                                              lambda md: misuse_calls(), "in-process", monkeypatch)
    fail_on(ours)
    check_misuse(proc, results)
