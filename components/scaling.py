"""The scaling-factor mechanism of the self-tuning fuzzy controller, per joint.

The input scaling factors of joint i are equal, A1_i = A2_i = A_i (z1 = A_i dq_i,
z2 = A_i ddq_i), and start at A0. While |dq_i| stays below its threshold they
grow linearly in time,

    dA_i/dt = rho * A0            (relative rate rho [1/s]),

up to the joint's bound ``scale_max_i``; as soon as |dq_i| reaches the threshold they
return to A0.

Discrete-time semantics over a communication step [t_n, t_n + h]. The state is
s_i(t_n), the scale the joint will use if its error is below threshold. With
e = dq_i(t_n), the joint error computed from the inputs held at t_n:

    used at t_n:    A_i(t_n)   = s_i(t_n)                  if |e| <  thr_i
                                 A0                        if |e| >= thr_i
    next state:     s_i(t_n+1) = min(s_i(t_n) + rho A0 h, scale_max_i) if |e| <  thr_i
                                 A0                                    if |e| >= thr_i

* The error of the sample t_n decides, for the output at t_n and for the
  growth over the step that follows; the error is held over the step.
* The reset takes effect at once: the sample at which |e| reaches the threshold
  is already computed with A0 (a large gain is never applied to a large error).
* Linear growth is exact on the grid: after k consecutive samples below the
  threshold (the first with A0), A = min(A0 + k rho A0 h, scale_max_i) up to
  rounding of the repeated sum.
* The bound is a clip applied after each increment; A_i stays in [A0, scale_max_i].

Units: A carries [1/rad] for z1 and [s/rad] for z2 (same number); rho [1/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import controller_kernel
from .params import Vec3

PAPER_THRESHOLD: Vec3 = (7.9858e-4, 3.7101e-4, 9.3099e-4)
"""Joint error thresholds of paper section 5 [rad]."""


@dataclass(frozen=True)
class ScalingParams:
    """Parameters of the scaling-factor mechanism.

    Parameters
    ----------
    A0 : float
        Initial (and reset) input scaling factor, paper section 5 [1/rad, s/rad].
    threshold : 3 floats
        |dq_i| below which A_i grows [rad], paper section 5.
    rate : float
        Relative growth rate rho [1/s]: dA/dt = rho * A0. Default 5 (A grows by
        A0 every 0.2 s; 10 -> 30 in 0.4 s, within the 2 s circle, yet slow against
        the joint loops' time constants of a few ms, so the loops see a
        quasi-static gain). Not in the paper.
    scale_max : float or 3 floats
        Upper bound of A [same unit as A0]: one bound for every joint, or one per
        joint (:func:`bounds`). Default 30 (3 A0). Not in the paper.
        The linearised sampled joint-3 loop loses stability at A = 36 for
        h = 0.1 ms under Jacobi stepping (one step of delay; 107 without the
        delay), and at A = 4 (11.4) for h = 1 ms (docs/controller.md): 30 is
        safe for h <= 0.1 ms with either algorithm; at larger steps lower it
        or use fixed scaling.
    adaptive : bool
        False: A stays A0 (the "fuzzy-fixed" controller).
    """

    A0: float = 10.0
    threshold: Vec3 = PAPER_THRESHOLD
    rate: float = 5.0
    scale_max: float | Vec3 = 30.0
    adaptive: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.A0) and self.A0 > 0.0):
            raise ValueError(f"A0 must be finite and > 0, got {self.A0}")
        if len(self.threshold) != 3 or not all(t >= 0.0 and math.isfinite(t)
                                               for t in self.threshold):
            raise ValueError(f"threshold needs three finite values >= 0, got {self.threshold}")
        if not (math.isfinite(self.rate) and self.rate >= 0.0):
            raise ValueError(f"rate must be finite and >= 0, got {self.rate}")
        top = self.scale_max
        if not isinstance(top, (int, float)) and len(top) != 3:
            raise ValueError(f"scale_max needs one value or three, got {top}")
        for k, value in enumerate(bounds(self)):
            if not (value >= self.A0):
                name = "scale_max" if isinstance(top, (int, float)) else f"scale_max[{k + 1}]"
                raise ValueError(f"{name} ({value}) must be >= A0 ({self.A0})")


def bounds(p: ScalingParams) -> Vec3:
    """The bound of each joint [1/rad]: ``p.scale_max`` three times if it is one value."""
    top = p.scale_max
    if isinstance(top, (int, float)):
        return (float(top), float(top), float(top))
    return (float(top[0]), float(top[1]), float(top[2]))


def initial_scale(p: ScalingParams) -> Vec3:
    """The scaling state at the start: A0 for every joint."""
    return (p.A0, p.A0, p.A0)


def scale_used(state: Vec3, dq_err: Vec3, p: ScalingParams) -> Vec3:
    """Scaling factors A_i(t_n) used for the output at t_n.

    Parameters
    ----------
    state : 3 floats
        s_i(t_n).
    dq_err : 3 floats
        Joint errors dq_i(t_n) [rad].
    p : ScalingParams
    """
    if not p.adaptive:
        return (p.A0, p.A0, p.A0)
    # per joint: the state while |e| < threshold, else A0 (written out: the controller's
    # inner loop, 4x faster than a generator)
    (s1, s2, s3), (e1, e2, e3), (t1, t2, t3), a0 = state, dq_err, p.threshold, p.A0
    return (s1 if abs(e1) < t1 else a0, s2 if abs(e2) < t2 else a0, s3 if abs(e3) < t3 else a0)


def scale_next(state: Vec3, dq_err: Vec3, h: float, p: ScalingParams) -> Vec3:
    """Scaling state s_i(t_n + h) after a step of length ``h`` [s] from t_n.

    Parameters
    ----------
    state : 3 floats
        s_i(t_n).
    dq_err : 3 floats
        Joint errors dq_i(t_n) [rad] (held over the step).
    h : float
        Step length [s], >= 0.
    p : ScalingParams
    """
    if not p.adaptive:
        return (p.A0, p.A0, p.A0)
    m1, m2, m3 = bounds(p)
    (s1, s2, s3), (e1, e2, e3), (t1, t2, t3) = state, dq_err, p.threshold
    return controller_kernel.scale_next(s1, s2, s3, e1, e2, e3, t1, t2, t3,
                                        p.rate * p.A0 * h, m1, m2, m3, p.A0)
