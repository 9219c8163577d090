"""The figures' blanks kept between runs: a kept blank draws the figure drawn afresh, and
only a blank of these settings, readable and made of the figures' classes, is taken."""
import os
import pickle

import matplotlib as mpl
import pytest

from puma_cosim.study import blank_store, plots
from puma_cosim.study.blank_store import BlankStore
from test_figures import results


def test_a_kept_blank_draws_the_figure_drawn_afresh(tmp_path, monkeypatch):
    """Kept by one run (its span and title), taken by another (span, title, data limits of
    its own): every figure's bytes are those drawn without a blank."""
    store = BlankStore(tmp_path / "blanks")
    plots.Blanks((0.0, 2.0), title="run", store=store)
    assert sorted(p.name for p in store.folder.iterdir()) == sorted(
        f"{kind}-{store.key}.pickle" for kind in plots.COSTS)

    def made(kind):
        raise AssertionError(f"the blank of {kind} was made, not taken")

    monkeypatch.setattr(plots, "_new_blank", made)
    taken = plots.Blanks((0.0, 5.0), title="another run", store=BlankStore(store.folder))
    data = results(n=4001, scale=1e3, offset=-17.0)
    on_kept, afresh = tmp_path / "kept", tmp_path / "afresh"
    on_kept.mkdir(), afresh.mkdir()
    jobs = plots.figure_jobs(data, on_kept, "another run", blanks=taken)
    assert [j.kind for j in jobs] == list(plots.COSTS)
    for job, fresh in zip(jobs, plots.figure_jobs(data, afresh, "another run")):
        for p, q in zip(job.draw(), fresh.draw()):
            assert p.read_bytes() == q.read_bytes(), p.name


def test_a_blank_of_other_settings_is_not_taken_and_gives_way_when_kept(tmp_path):
    store = BlankStore(tmp_path)
    plots.Blanks(kinds=["voltages"], store=store)
    with mpl.rc_context({"lines.linewidth": 2.5}):
        thicker = BlankStore(tmp_path)
        assert thicker.key != store.key
        assert thicker.take("voltages") is None
        plots.Blanks(kinds=["voltages"], store=thicker)
        assert thicker.take("voltages") is not None
    assert [p.name for p in tmp_path.iterdir()] == [f"voltages-{thicker.key}.pickle"]
    assert store.take("voltages") is None


@pytest.mark.parametrize("part", ["version", "source"])
def test_the_key_names_matplotlibs_version_and_the_figures_source(part, tmp_path,
                                                                  monkeypatch):
    before = blank_store.key()
    if part == "version":
        monkeypatch.setattr(mpl, "__version__", mpl.__version__ + ".post1")
    else:
        changed = tmp_path / "plots.py"
        changed.write_bytes(open(plots.__file__, "rb").read() + b"\n# changed\n")
        monkeypatch.setattr(plots, "__file__", str(changed))
    assert blank_store.key() != before


class Planted:
    """A pickle that, loaded, would make a folder."""

    def __init__(self, folder):
        self.folder = folder

    def __reduce__(self):
        return os.makedirs, (str(self.folder),)


@pytest.mark.parametrize("content", ["empty", "garbage", "truncated", "foreign"])
def test_an_unreadable_or_foreign_blank_counts_as_missing_and_is_made_again(
        tmp_path, content):
    store = BlankStore(tmp_path / "blanks")
    plots.Blanks(kinds=["voltages"], store=store)
    path = store.path("voltages")
    planted = tmp_path / "planted"
    path.write_bytes({"empty": b"", "garbage": b"not a pickle",
                      "truncated": path.read_bytes()[:1000],
                      "foreign": pickle.dumps(Planted(planted))}[content])
    assert store.take("voltages") is None
    assert not planted.exists()
    made = plots.Blanks(kinds=["voltages"], store=store)
    assert made.take("voltages") is not None and store.take("voltages") is not None


def test_a_folder_that_cannot_be_written_keeps_nothing_and_the_blank_is_made(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    store = BlankStore(blocker / "blanks")
    made = plots.Blanks(kinds=["path"], store=store)
    assert made.take("path") is not None and store.take("path") is None
