"""Fixed-step integration of one communication step: classical Runge-Kutta 4.

The plant FMU's documented method. A communication step [t, t + h] is split
into ``substeps`` = n equal substeps of length dt = h / n. Substep k starts at
t_k = t + k h / n (computed from k, never accumulated) and takes the classical
fourth-order Runge-Kutta step

    k1 = f(t_k, y),              k2 = f(t_k + dt/2, y + dt/2 k1),
    k3 = f(t_k + dt/2, y + dt/2 k2),   k4 = f(t_k + dt, y + dt k3),
    y <- y + dt/6 (k1 + 2 k2 + 2 k3 + k4).

The input u is held constant over the whole communication step (zero-order
hold). Local error O(dt^5), global error O(dt^4); no error control, no
event handling. Four evaluations of f per substep.
"""

from __future__ import annotations

from typing import Callable, Sequence, TypeVar

P = TypeVar("P")
Derivatives = Callable[[float, Sequence[float], Sequence[float], P], Sequence[float]]


def integrate(f: Derivatives, t: float, x: Sequence[float], h: float,
              u: Sequence[float], p: P, substeps: int = 1) -> list[float]:
    """State at t + h from the state ``x`` at ``t``, by RK4 in ``substeps`` substeps.

    Parameters
    ----------
    f : callable
        ``f(t, x, u, p) -> dx/dt``, the uniform block signature.
    t : float
        Start of the communication step [s].
    x : sequence of float
        State at ``t``; not modified.
    h : float
        Communication step [s], > 0 (0 returns a copy of ``x``).
    u : sequence of float
        Inputs, held constant over the step (ZOH).
    p
        Parameters passed through to ``f``.
    substeps : int
        Number n >= 1 of equal RK4 substeps.

    Returns
    -------
    list of float
        The state at t + h.
    """
    n = int(substeps)
    if n < 1 or n != substeps:
        raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
    if not h > 0.0:
        if h == 0.0:
            return list(x)
        raise ValueError(f"step h must be positive, got {h!r}")
    dt = h / n
    half = 0.5 * dt
    sixth = dt / 6.0
    y = list(x)
    for k in range(n):
        tk = t + k * h / n
        tm = t + (k + 0.5) * h / n
        k1 = f(tk, y, u, p)
        k2 = f(tm, [a + half * b for a, b in zip(y, k1)], u, p)
        k3 = f(tm, [a + half * b for a, b in zip(y, k2)], u, p)
        k4 = f(t + (k + 1) * h / n, [a + dt * b for a, b in zip(y, k3)], u, p)
        y = [a + sixth * (b1 + 2.0 * (b2 + b3) + b4)
             for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]
    return y
