"""The speed work changes no result: optimized paths equal the unoptimized ones to 1e-12.

* an FMI run of paper-a (Jacobi, h = 1e-4 s) and of paper-b (Gauss-Seidel, h = 1e-3 s,
  through the disturbance pulse) under our master equals the closed loop stepped
  in-process from ``components`` (``puma_cosim.study.reference.simulate``), every exchanged sample,
  to 1e-12 (it is in fact bit-equal).

The native layer's fast path against pythonfmu's own binary: tests/fmus/test_served_calls.py.
"""
from pathlib import Path

import numpy as np
import pytest

from samples import COLUMNS, fmi_samples

from puma_cosim.study import reference


TOL = 1e-12


@pytest.mark.parametrize("name, algorithm, step, stop, variant", [
    ("paper-a", "jacobi", 1e-4, 0.1, "calm"),
    ("paper-b", "gauss-seidel", 1e-3, 1.4, "calm"),
    ("paper-b", "jacobi", 1e-3, 1.4, "extended"),
])
def test_fmi_run_equals_the_unoptimized_in_process_loop(project_fmus, name, algorithm,
                                                        step, stop, variant):
    fmu_dir = Path(project_fmus["PumaPlant"]).parent
    got = fmi_samples(fmu_dir, name, algorithm, step, stop, variant)
    lp = reference.loop(name, "fuzzy", variant=variant, step=step, algorithm=algorithm)
    loop = reference.simulate(lp, step=step, algorithm=algorithm, stop=stop, interval=1)
    want = np.column_stack([loop[c] for c in COLUMNS])
    assert got.shape == want.shape == (round(stop / step) + 1, len(COLUMNS))
    assert np.max(np.abs(got - want)) <= TOL
