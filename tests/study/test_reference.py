"""puma_cosim.study.reference: the in-process sampled loop equals the FMUs; the co-simulation converges
to the monolithic reference at order about 1."""

import numpy as np
import pytest

from puma_cosim.study import compare, reference


@pytest.mark.parametrize("algorithm,variant", [("jacobi", "calm"),
                                               ("gauss-seidel", "extended")])
def test_in_process_loop_equals_the_fmu_cosimulation(algorithm, variant):
    lp = reference.loop("paper-b", "fuzzy", variant=variant, step=1e-4, algorithm=algorithm)
    mine = reference.simulate(lp, step=1e-4, algorithm=algorithm, stop=0.03)
    fmus, facts = compare.run_fmus("paper-b", "fuzzy", variant, 1e-4, 0.03, algorithm)
    assert facts["status"] == "ok" and len(mine) == len(fmus)
    for name in ("plant.pos[1]", "plant.q[3]", "controller.v[2]", "controller.scale[3]"):
        np.testing.assert_allclose(mine[name], fmus[name], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("controller", ["pd", "fuzzy-fixed"])
def test_cosimulation_converges_to_the_monolithic_reference(controller):
    lp = reference.loop("paper-a", controller)
    ref = reference.monolithic(lp, stop=0.1, rtol=1e-9, atol=1e-11)
    steps = (4e-4, 2e-4, 1e-4)
    for alg in reference.ALGORITHMS:
        errs = [reference.cosim_error(reference.simulate(lp, h, alg, stop=0.1), ref)["max_m"]
                for h in steps]
        local, order = reference.observed_orders(steps, errs)
        assert errs[0] > errs[1] > errs[2]
        assert 0.7 < order < 1.6, (alg, errs)


def test_adaptive_reference_handles_the_scaling_events():
    lp = reference.loop("paper-a", "fuzzy", {"controller.threshold[1]": 10.0,
                                             "controller.threshold[2]": 10.0,
                                             "controller.threshold[3]": 10.0})
    ref = reference.monolithic(lp, stop=0.05, rtol=1e-8, atol=1e-10)
    # Always armed: A grows linearly at rho A0 from A0.
    a = ref.state(np.array([0.05]))[9:12, 0]
    np.testing.assert_allclose(a, 10.0 + lp.controller.rate * 10.0 * 0.05, rtol=1e-9)


def test_the_monolithic_reference_refuses_integral_action():
    with pytest.raises(reference.ReferenceSolutionError, match="integral"):
        reference.monolithic(reference.loop("paper-a", "fuzzy", variant="extended"), stop=0.01)
