"""The generic FMI 2.0 co-simulation master: no part of it knows the paper's study.

Roles, one module each (docs/architecture.md):

* ``system``, ``ssp``: the system model (instances, connections, start values) and
  its SSP 1.0 files;
* ``validate``: every problem of a system against its FMUs' model descriptions;
* ``ordering``: the Gauss-Seidel order and what it means for feedback cycles;
* ``fmi``: the FMI layer (statuses, errors, callbacks, one FMU instance);
* ``wiring``: the typed exchange tables (output arrays, input links);
* ``algorithms``: Jacobi and Gauss-Seidel, each the plan of one step's FMI calls;
* ``stepping``: that plan repeated, in compiled C or in Python;
* ``hooks``: the observer, step-observer and manipulator protocols;
* ``recorders``: observers that write or keep results;
* ``execution``: :class:`Simulation`, the lifecycle, hooks and failure policy.
"""
from cosim.master.execution import (ExtractedFmus, RunResult, RunStatus, Simulation,
                                    SimulationError, default_order, fmi_callbacks,
                                    order_notes, print_log, steps_between)

__all__ = ["ExtractedFmus", "RunResult", "RunStatus", "Simulation", "SimulationError",
           "default_order", "fmi_callbacks", "order_notes", "print_log", "steps_between"]
