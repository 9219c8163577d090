"""The collector paused over a block: off inside, what exists frozen after, its state kept."""
import gc

import pytest

from puma_cosim.cli import collector


@pytest.mark.parametrize("enabled", [True, False])
def test_paused_turns_the_collector_off_then_freezes_and_restores_it(enabled):
    was = gc.isenabled()
    (gc.enable if enabled else gc.disable)()
    try:
        frozen = gc.get_freeze_count()
        with pytest.raises(RuntimeError):
            with collector.paused():
                assert not gc.isenabled()
                made = [[k] for k in range(1000)]      # tracked containers
                raise RuntimeError("leaves the block")
        assert gc.isenabled() is enabled
        assert gc.get_freeze_count() >= frozen + len(made)
    finally:
        gc.unfreeze()
        (gc.enable if was else gc.disable)()
