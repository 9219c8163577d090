"""What is built from a parameter set, made once per set."""

from __future__ import annotations

import functools


def per_parameter_set(build):
    """``build(p)`` made once per parameter set ``p`` and looked up by its identity (hashing
    a nested frozen dataclass costs microseconds); at most 256 kept."""
    made: dict[int, tuple] = {}

    @functools.wraps(build)
    def cached(p):
        hit = made.get(id(p))
        if hit is not None and hit[0] is p:
            return hit[1]
        value = build(p)
        if len(made) >= 256:
            made.clear()
        made[id(p)] = (p, value)         # holds p, so its id stays unique
        return value
    return cached
