"""The physics and control library of the PUMA 560 study, free of FMI: kinematics,
dynamics, DC motors, integrators, TS fuzzy inference, the scaling mechanism, the
inverse-Jacobian strategy, the controllers and the trajectory (docs/model.md,
docs/controller.md)."""
