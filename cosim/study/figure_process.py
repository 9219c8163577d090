"""A run's figures drawn in forked processes, which import matplotlib while the run steps.

:class:`FigureProcess` forks when it is made, before the run loads its FMUs: the child
ignores SIGINT and SIGTERM (an interrupted run stops orderly and still draws its
figures), imports :mod:`puma_cosim.study.plots` (matplotlib, about half a second, beside
the run; without the setters' docstrings, :func:`_skip_setter_docs`), draws a small
figure once (:func:`puma_cosim.study.plots.warm_up`) and waits for one job. :meth:`FigureProcess.draw` sends it the results and
waits for the answer: the child forks once more and the two processes draw half of the
figures each (:func:`split`). The command's wall time includes all of it: ``draw``
returns when every figure is written, and raises what drawing raised. Where there is
no fork (no ``os.fork``, or another Python thread runs) or the child is gone, ``draw``
draws in this process.
"""
from __future__ import annotations

import gc
import os
import pickle
import signal
import sys
import threading
import traceback
from pathlib import Path


class FigureProcess:
    """The process that will draw a run's figures (module docstring); a context manager
    that ends it if no figures were asked for. ``fork=False``: none, ``draw`` draws here."""

    def __init__(self, fork: bool = True):
        self.pid: int | None = None
        self._job = self._answer = None
        if not (fork and hasattr(os, "fork")) or threading.active_count() > 1:
            return
        job_r, job_w = os.pipe()
        answer_r, answer_w = os.pipe()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        stops = {signal.SIGINT, signal.SIGTERM}
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, stops)   # until the child
        try:                                                       # ignores them
            pid = os.fork()
            if pid == 0:
                _serve(job_r, answer_w, blocked)                   # does not return
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        os.close(job_r)
        os.close(answer_w)
        self.pid, self._job, self._answer = pid, job_w, answer_r

    def draw(self, results, out_dir, title: str = "", envelope_table=None,
             **names) -> list[Path]:
        """Every figure of ``results`` (:func:`puma_cosim.study.plots.figure_jobs`, with
        its arguments) written into ``out_dir``; their paths."""
        job = {"results": results, "out_dir": str(out_dir), "title": title,
               "envelope_table": envelope_table, **names}
        answer = self._ask(job)
        if answer is None:                   # no child, or it is gone: draw here
            from puma_cosim.study.plots import figure_jobs

            answer = _draw_all(figure_jobs(**job))
        return _result(answer)

    def _ask(self, job: dict):
        if self.pid is None:
            return None
        try:
            with os.fdopen(self._job, "wb") as pipe:
                self._job = None
                pickle.dump(job, pipe, protocol=pickle.HIGHEST_PROTOCOL)
            with os.fdopen(self._answer, "rb") as pipe:
                self._answer = None
                return pickle.load(pipe)
        except (OSError, EOFError, pickle.UnpicklingError):
            return None
        finally:
            self.close()

    def close(self) -> None:
        """End the child (at once, if it is still waiting for a job) and the pipes."""
        for fd in (self._job, self._answer):
            if fd is not None:
                os.close(fd)
        self._job = self._answer = None
        if self.pid is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
                os.waitpid(self.pid, 0)
            except (ProcessLookupError, ChildProcessError):   # reaped elsewhere
                pass
            self.pid = None

    def __enter__(self) -> "FigureProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def split(costs: list[float]) -> tuple[list[int], list[int]]:
    """The indices of ``costs`` in two groups of nearly equal total cost (the largest
    first, each to the lighter group), each in increasing order."""
    groups: tuple[list[int], list[int]] = ([], [])
    totals = [0.0, 0.0]
    for i in sorted(range(len(costs)), key=lambda i: -costs[i]):
        lighter = 0 if totals[0] <= totals[1] else 1
        groups[lighter].append(i)
        totals[lighter] += costs[i]
    return sorted(groups[0]), sorted(groups[1])


def _result(answer) -> list[Path]:
    if answer[0] == "ok":
        return [Path(p) for p in answer[1]]
    _, error, text = answer
    error.add_note(f"in the process drawing the figures:\n{text}")
    raise error


def _draw_all(jobs) -> tuple:
    """``("ok", paths)`` of drawing ``jobs`` in turn, or ``("error", exception, traceback)``."""
    try:
        return "ok", [str(p) for job in jobs for p in job.draw()]
    except Exception as error:           # handed to the parent, raised there
        try:
            pickle.dumps(error)
        except Exception:
            error = RuntimeError(f"{type(error).__name__}: {error}")
        return "error", error, traceback.format_exc()


def _draw_in_two(jobs) -> tuple:
    """:func:`_draw_all` of ``jobs``, half of them (by cost) in a forked process."""
    if len(jobs) < 2:
        return _draw_all(jobs)
    mine, theirs = split([job.cost for job in jobs])
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        _reply(write, _draw_all([jobs[i] for i in theirs]))
        os._exit(0)
    os.close(write)
    first = _draw_all([jobs[i] for i in mine])
    try:
        with os.fdopen(read, "rb") as pipe:
            second = pickle.load(pipe)
    except (OSError, EOFError, pickle.UnpicklingError):
        second = _draw_all([jobs[i] for i in theirs])   # it died: draw its share here
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass
    for answer in (first, second):
        if answer[0] != "ok":
            return answer
    # each job's paths in the jobs' order: job i wrote what it returned
    by_job = dict(zip(mine, _per_job(jobs, mine, first[1])))
    by_job.update(zip(theirs, _per_job(jobs, theirs, second[1])))
    return "ok", [p for i in range(len(jobs)) for p in by_job[i]]


def _per_job(jobs, indices: list[int], paths: list[str]) -> list[list[str]]:
    out, at = [], 0
    for i in indices:
        out.append(paths[at:at + jobs[i].count])
        at += jobs[i].count
    return out


def _reply(fd: int, answer) -> None:
    try:
        with os.fdopen(fd, "wb") as pipe:
            pickle.dump(answer, pipe, protocol=pickle.HIGHEST_PROTOCOL)
    except OSError:                          # the parent is gone
        pass


def _serve(job_fd: int, answer_fd: int, mask) -> None:
    """The child: import the figures' module, draw the one job asked for, exit."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        _detach()
        _skip_setter_docs()
        from puma_cosim.study.plots import figure_jobs, warm_up

        warm_up()
        gc.freeze()     # out of the collections: fewer shared pages copied after a fork
        with os.fdopen(job_fd, "rb") as pipe:
            job = pickle.load(pipe)
        _reply(answer_fd, _draw_in_two(figure_jobs(**job)))
    except BaseException:                    # no job (EOF: the run wants no figures)
        pass
    finally:
        os._exit(0)


def _skip_setter_docs() -> None:
    """matplotlib writes the docstring of every artist class's ``set`` from its setters
    (``matplotlib.artist.kwdoc``) as it imports them: 0.13-0.25 s of the import here,
    text a process that only draws never shows. Not done if matplotlib is imported
    already (the parent drew before)."""
    if "matplotlib.figure" in sys.modules:
        return
    import matplotlib.artist

    matplotlib.artist.kwdoc = lambda *args, **kwargs: ""


def _detach() -> None:
    """Standard streams to /dev/null: a reader of the run's output (a pipe) sees its end
    when the run ends. Other inherited descriptors stay open: closing them would leave
    their Python objects to close the same numbers later, reused by then (the run's
    lock on ``--out`` is not among them: the fork comes first)."""
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)
