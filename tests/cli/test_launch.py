"""The ``puma-cosim`` script forks a run's figure process before the command line's
imports, and a command that does not take it leaves no process behind."""
import json
import os
import subprocess
import sys

import pytest

from puma_cosim import launch
from puma_cosim.study import figure_process


@pytest.mark.parametrize("words, draws", [
    (["run", "paper-a"], True),
    (["--debug", "run", "paper-a", "--out", "o"], True),
    (["run", "paper-a", "--no-figures"], False),
    (["run", "-h"], False),
    (["run", "paper-a", "--help"], False),
    (["validate", "run"], False),
    (["build", "--out", "run"], False),
    ([], False),
])
def test_a_run_that_may_draw_is_told_from_its_words(words, draws):
    assert launch.draws_figures(words) is draws


SCRIPT = """\
import json, os, sys
from puma_cosim import launch
from puma_cosim.study import figure_process

forked = []
fork = figure_process.FigureProcess.__init__

def recording(self, *args, **kwargs):
    fork(self, *args, **kwargs)
    forked.append([self.pid, "puma_cosim.master" in sys.modules, "fmpy" in sys.modules])
    with open({record!r}, "w") as f:
        json.dump(forked, f)

figure_process.FigureProcess.__init__ = recording
sys.argv = ["puma-cosim", *{argv!r}]
launch.console()
"""


def script(argv: list[str], tmp_path, env) -> tuple[subprocess.CompletedProcess, list]:
    """``puma-cosim ARGV`` through :func:`launch.console` in a fresh interpreter, with
    each figure process forked: (its pid, whether the master and fmpy were imported)."""
    record = tmp_path / "forked.json"
    proc = subprocess.run([sys.executable, "-c", SCRIPT.format(record=str(record), argv=argv)],
                          capture_output=True, text=True, env=env, timeout=300)
    return proc, json.loads(record.read_text()) if record.exists() else []


@pytest.fixture
def env(scenario_cache):
    return {**os.environ, "PUMA_COSIM_CACHE": str(scenario_cache)}


def test_a_run_forks_its_figure_process_before_the_master_and_draws_there(tmp_path, env):
    out = tmp_path / "o"
    proc, forked = script(["run", "paper-a", "--stop", "0.01", "--out", str(out)],
                          tmp_path, env)
    assert proc.returncode == 0, proc.stderr
    assert [imported for _, *imported in forked] == [[False, False]]   # one, early
    summary = json.loads((out / "summary.json").read_text())
    assert summary["figures"] and all((out / name).is_file() for name in summary["figures"])


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


@pytest.mark.parametrize("words", [["run", "no-such-system.ssp"],
                                   ["run", "paper-a", "--stop", "abc"],
                                   ["run", "paper-a", "--stop", "1e-4"]],
                         ids=["missing file", "bad argument", "one row: no figures"])
def test_a_command_that_does_not_draw_leaves_no_figure_process(words, tmp_path, env):
    """Ended when the command ends (its child would otherwise import matplotlib on for
    half a second), whether the command failed or drew nothing."""
    proc, forked = script([*words, "--out", str(tmp_path / "o")], tmp_path, env)
    assert proc.returncode == (0 if words[-1] == "1e-4" else 2), proc.stderr
    assert len(forked) == 1
    assert gone(forked[0][0])


def test_a_run_takes_the_early_process_or_forks_its_own(monkeypatch):
    monkeypatch.setattr(figure_process, "_EARLY", [])
    figure_process.fork_early()
    early = figure_process._EARLY[0]
    with figure_process.started() as taken:
        assert taken is early and taken.pid is not None and not figure_process._EARLY
    assert early.pid is None
    figure_process.fork_early()
    pid = figure_process._EARLY[0].pid
    refused = figure_process.started(fork=False)          # --no-figures: ended at once
    assert refused.pid is None and gone(pid)
    with figure_process.started() as own:
        assert own.pid is not None and own is not early
    figure_process.end_early()                            # nothing left to end
