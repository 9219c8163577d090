"""The physics and control library of the PUMA 560 study, free of FMI: kinematics,
dynamics, DC motors, integrators, TS fuzzy inference, the scaling mechanism, the
inverse-Jacobian strategy, the controllers and the trajectory (docs/model.md,
docs/controller.md). Its hot paths may be compiled (docs/performance.md)."""

from pathlib import Path as _Path

from .extension_check import prefer_fresh_sources as _prefer_fresh_sources

_prefer_fresh_sources(__name__, _Path(__file__).parent)
