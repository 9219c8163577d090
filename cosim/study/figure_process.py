"""A run's figures drawn in forked processes, which import matplotlib while the run steps.

:class:`FigureProcess` forks when it is made, before the run loads its FMUs: the child
ignores SIGINT and SIGTERM (an interrupted run stops orderly and still draws its
figures), imports :mod:`puma_cosim.study.plots` (matplotlib; without the setters'
docstrings, :func:`_skip_setter_docs`) and forks once more, before either opens a font
(matplotlib's fonts read through a file offset that forked processes would share).
Each of the two makes its share of the figures before their data (:func:`groups`,
:class:`puma_cosim.study.plots.Blanks`, taken from the cache where an earlier run kept
them: :mod:`puma_cosim.study.blank_store`) at a lower priority than the run
(:data:`NICE`), and waits. :meth:`FigureProcess.draw` sends the results to the child,
which hands them on; each draws its share and ``draw`` returns
when every figure is written, raising what drawing raised. The command's wall time
includes all of it. Where there is no fork (no ``os.fork``, or another Python thread
runs) or the child is gone, ``draw`` draws in this process; a child forked from a
process that had matplotlib loaded draws alone.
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
    that ends it if no figures were asked for. ``fork=False``: none, ``draw`` draws here;
    ``span``: the run's start and stop time [s], for the figures' time axes (or later,
    with the run's title: :meth:`prepare`)."""

    def __init__(self, fork: bool = True, span: tuple[float, float] | None = None):
        self.pid: int | None = None
        self._setup = self._job = self._answer = None
        if not (fork and hasattr(os, "fork")) or threading.active_count() > 1:
            return
        setup_r, setup_w = os.pipe()
        job_r, job_w = os.pipe()
        answer_r, answer_w = os.pipe()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        stops = {signal.SIGINT, signal.SIGTERM}
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, stops)   # until the child
        try:                                                       # ignores them
            pid = os.fork()
            if pid == 0:
                os.close(setup_w)
                _serve(setup_r, job_r, answer_w, blocked)          # does not return
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        for fd in (setup_r, job_r, answer_w):
            os.close(fd)
        self.pid, self._setup, self._job, self._answer = pid, setup_w, job_w, answer_r
        if span is not None:
            self.prepare(span, None)

    def prepare(self, span: tuple[float, float] | None, title: str | None) -> None:
        """The run's ``span`` (as in the constructor) and ``title`` (as :meth:`draw` will
        be given it: its figures' titles are laid out before the data comes), for the
        blanks; once, before :meth:`draw` (which asks it with neither if not)."""
        if self._setup is not None:
            try:
                _send(self._setup, (span, title))
            except OSError:                      # the child is gone: draw will draw here
                pass
            self._setup = None

    def draw(self, results, out_dir, title: str = "", envelope_table=None,
             **names) -> list[Path]:
        """Every figure of ``results`` (:func:`puma_cosim.study.plots.figure_jobs`, with
        its arguments) written into ``out_dir``; their paths."""
        job = {"results": results, "out_dir": str(out_dir), "title": title,
               "envelope_table": envelope_table, **names}
        self.prepare(None, None)
        answer = self._ask(job)
        if answer is None:                   # no child, or it is gone: draw here
            from puma_cosim.study.plots import figure_jobs

            _use_the_store()
            answer = _draw_all(figure_jobs(**job))
        return _result(answer)

    def _ask(self, job: dict):
        if self.pid is None:
            return None
        try:
            _send(self._job, job)
            self._job = None
            return _receive(self._answer)
        except (OSError, EOFError, pickle.UnpicklingError):
            return None
        finally:
            self._answer = None
            self.close()

    def close(self) -> None:
        """End the child (at once, if it is still waiting for a job) and the pipes."""
        for fd in (self._setup, self._job, self._answer):
            if fd is not None:
                os.close(fd)
        self._setup = self._job = self._answer = None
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


_EARLY: list[FigureProcess] = []
"""The process :func:`fork_early` forked (one at most), until :func:`started` takes it."""


def fork_early() -> None:
    """Fork the figure process now, before the command line's imports (the ``puma-cosim``
    script, :mod:`puma_cosim.launch`); the run takes it with :func:`started`."""
    end_early()
    _EARLY.append(FigureProcess())


def started(fork: bool = True) -> FigureProcess:
    """The figure process :func:`fork_early` forked (ended, if ``fork`` is false), or a
    new :class:`FigureProcess` (``fork``)."""
    if not _EARLY:
        return FigureProcess(fork=fork)
    early = _EARLY.pop()
    if not fork:
        early.close()
    return early


def end_early() -> None:
    """End the process :func:`fork_early` forked if no run took it."""
    if _EARLY:
        _EARLY.pop().close()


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


def groups(costs: dict[str, float]) -> tuple[set[str], set[str]]:
    """The kinds of figures (``costs``: their drawing times) of the two drawing
    processes, by :func:`split`."""
    kinds = list(costs)
    first, second = split([costs[k] for k in kinds])
    return {kinds[i] for i in first}, {kinds[i] for i in second}


def _send(fd: int, item) -> None:
    with os.fdopen(fd, "wb") as pipe:
        pickle.dump(item, pipe, protocol=pickle.HIGHEST_PROTOCOL)


def _receive(fd: int):
    with os.fdopen(fd, "rb") as pipe:
        return pickle.load(pipe)


def _result(answer) -> list[Path]:
    if answer[0] == "ok":
        return [Path(p) for paths in answer[1] for p in paths]
    _, error, text = answer
    error.add_note(f"in the process drawing the figures:\n{text}")
    raise error


STORE = "figure-text.pickle"
"""The file in puma-cosim's cache (:func:`puma_cosim.cache.root`) that keeps the texts'
sizes, layouts and glyphs the drawing processes computed, for the next ones
(:class:`puma_cosim.study.agg_text.Store`)."""


def _blank_store():
    """The figures' blanks kept in the cache (:mod:`puma_cosim.study.blank_store`)."""
    from puma_cosim.study.blank_store import BlankStore

    return BlankStore()


def _use_the_store():
    """:mod:`puma_cosim.study.agg_text` with the memos of :data:`STORE` taken."""
    from puma_cosim import cache
    from puma_cosim.study import agg_text

    agg_text.use_store(cache.root() / STORE)
    return agg_text


def _draw_all(jobs) -> tuple:
    """``("ok", [each job's paths])`` of drawing ``jobs`` in turn (what they computed of
    their texts then kept in :data:`STORE`, which :func:`_use_the_store` took),
    or ``("error", exception, traceback)``."""
    try:
        from puma_cosim.study import agg_text

        answer = "ok", [[str(p) for p in job.draw()] for job in jobs]
        agg_text.save_store()
        return answer
    except Exception as error:           # handed to the parent, raised there
        try:
            pickle.dumps(error)
        except Exception:
            error = RuntimeError(f"{type(error).__name__}: {error}")
        return "error", error, traceback.format_exc()


def _reply(fd: int, answer) -> None:
    try:
        _send(fd, answer)
    except OSError:                          # the parent is gone
        pass


def _serve(setup_fd: int, job_fd: int, answer_fd: int, mask) -> None:
    """The child: import the figures' module, read the run's span and title, fork the
    second drawing process, make its share of the figures' blanks for them, draw the job
    asked for, exit."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        gc.disable()                         # for good: it ends when it has drawn, and
                                             # a collection after the forks would write
                                             # to the pages of all its objects
        _detach()
        _yield_to_the_run()
        fresh = _skip_setter_docs()
        from puma_cosim.study import plots

        _use_the_store()
        store = _blank_store()
        span, title = _receive(setup_fd)

        if not fresh:                        # its fonts may be open: one process
            _answer_job(job_fd, answer_fd, plots,
                        plots.Blanks(span, title=title, store=store), None)
        first, second = groups(plots.COSTS)
        forward_r, forward_w = os.pipe()
        back_r, back_w = os.pipe()
        pid = os.fork()
        if pid == 0:                         # the second: its share, answered to the first
            for fd in (job_fd, answer_fd, forward_w, back_r):
                os.close(fd)
            blanks = plots.Blanks(span, second, title, store)
            job = _receive(forward_r)
            _reply(back_w, _draw_all([j for j in plots.figure_jobs(**job, blanks=blanks)
                                      if j.kind in second]))
            os._exit(0)
        os.close(forward_r)
        os.close(back_w)
        _answer_job(job_fd, answer_fd, plots,
                    plots.Blanks(span, first, title, store),
                    (first, forward_w, back_r, pid))
    except BaseException:                    # no job (EOF: the run wants no figures)
        pass
    finally:
        os._exit(0)


def _answer_job(job_fd: int, answer_fd: int, plots, blanks, second) -> None:
    """Draw the job read from ``job_fd`` on ``blanks`` and answer it on ``answer_fd``;
    ``second``: (the kinds drawn here, the second process's job pipe, its answer
    pipe, its pid), or None to draw everything here."""
    job = _receive(job_fd)
    jobs = plots.figure_jobs(**job, blanks=blanks)
    if second is None:
        _reply(answer_fd, _draw_all(jobs))
        os._exit(0)
    kinds, forward, back, pid = second
    try:
        _send(forward, job)
    except OSError:
        pass
    mine = [i for i, j in enumerate(jobs) if j.kind in kinds]
    theirs = [i for i in range(len(jobs)) if i not in mine]
    answers = {tuple(mine): _draw_all([jobs[i] for i in mine])}
    try:
        answers[tuple(theirs)] = _receive(back)
    except (OSError, EOFError, pickle.UnpicklingError):     # it died: its share here
        answers[tuple(theirs)] = _draw_all([jobs[i] for i in theirs])
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass
    failed = [a for a in answers.values() if a[0] != "ok"]
    if failed:
        _reply(answer_fd, failed[0])
    else:                                    # each job's paths, in the jobs' order
        by_job = {i: paths for indices, (_, lists) in answers.items()
                  for i, paths in zip(indices, lists)}
        _reply(answer_fd, ("ok", [by_job[i] for i in range(len(jobs))]))
    os._exit(0)


NICE = 10
"""How much the drawing processes yield to the run they were forked from (``nice``):
on a machine with fewer free cores than processes their work before the data would
slow the run's stepping down; waiting for them, the run leaves them the cores."""


def _yield_to_the_run() -> None:
    try:
        os.nice(NICE)
    except OSError:
        pass


def _skip_setter_docs() -> bool:
    """matplotlib writes the docstring of every artist class's ``set`` from its setters
    (``matplotlib.artist.kwdoc``) and builds its signature from them (an
    ``inspect.Signature`` of every setter, found by reading each method's docstring) as it
    imports the classes: 0.2-0.3 s of the import here, for what a process that only
    draws never shows. The ``set`` methods themselves stay as they are. Whether
    matplotlib was still to be imported (else nothing is done: the parent had drawn
    before)."""
    if "matplotlib.figure" in sys.modules:
        return False
    import matplotlib.artist

    def flag_only(cls):                  # as matplotlib's, less the signature and text
        cls.set._autogenerated_signature = True

    matplotlib.artist.kwdoc = lambda *args, **kwargs: ""
    matplotlib.artist.Artist._update_set_signature_and_docstring = classmethod(flag_only)
    return True


def _detach() -> None:
    """Standard streams to /dev/null: a reader of the run's output (a pipe) sees its end
    when the run ends. Other inherited descriptors stay open: closing them would leave
    their Python objects to close the same numbers later, reused by then (the run's
    lock on ``--out`` is not among them: the fork comes first)."""
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)
