"""The generic co-simulation master of FMI 2.0 and FMI 3.0 Co-Simulation FMUs, alone or
mixed: no part of it knows the paper's study.

Roles, one module each (docs/architecture.md):

* ``system``, ``ssp``: the system model (instances, connections, start values) and
  its SSP 1.0 and 2.0 files;
* ``validate``: every problem of a system against its FMUs' model descriptions;
* ``ordering``: the Gauss-Seidel order and what it means for feedback cycles;
* ``fmi_rules``: the FMI 2.0 and 3.0 calling rules, shared with the project's FMUs;
* ``fmi``: the FMI layer (statuses, errors, callbacks, one FMI 2.0 instance, backends);
* ``fmi3``: one FMI 3.0 Co-Simulation instance, and what the master does not run;
* ``kinds``: how each FMI type is stored, got and set, and which connections keep
  every value;
* ``arrays``: FMI 3.0 array variables as elements ``name[i,j]``;
* ``wiring``: the typed exchange tables (output arrays, input reads and writes);
* ``algorithms``: Jacobi and Gauss-Seidel, each the plan of one step's FMI calls;
* ``stepping``: that plan repeated, in compiled C or in Python;
* ``hooks``: the observer, step-observer and manipulator roles;
* ``recorders``: observers that write or keep results;
* ``run_times``, ``run_result``: the times of a run, and how it ended;
* ``variables``: a run's variables by name (read, set, units, start values);
* ``failure_policy``: what an FMI failure or a non-finite value ends;
* ``requested_end``: an FMU's request to end the simulation;
* ``execution``: :class:`Simulation`, the construction and lifecycle of a run, its hooks
  and stop requests.

Messages (the FMUs' and the master's) go to the ``logging`` loggers ``puma_cosim.fmu``
and ``puma_cosim.master`` (:func:`~puma_cosim.master.fmi.log_message`).
"""
from puma_cosim.master.execution import Simulation
from puma_cosim.master.fmi import (FmiCallError, FmiStatus, FmuFileError, FmuFiles, fmi_callbacks,
                                   log_message)
from puma_cosim.master.hooks import Manipulator, Observer, StepObserver
from puma_cosim.master.ordering import default_order, order_notes
from puma_cosim.master.run_result import RunResult, RunStatus, SimulationError
from puma_cosim.master.run_times import steps_between
from puma_cosim.master.system import Connection, DefaultExperiment, System

__all__ = ["Connection", "DefaultExperiment", "FmiCallError", "FmiStatus", "FmuFileError",
           "FmuFiles", "Manipulator", "Observer", "RunResult", "RunStatus", "Simulation",
           "SimulationError", "StepObserver", "System", "default_order", "fmi_callbacks",
           "log_message", "order_notes", "steps_between"]
