"""Drive one FMU instance directly through fmpy, its log messages collected (test helpers)."""
import shutil
from pathlib import Path


def close_slave(slave, terminate: bool = True) -> None:
    """fmi2Terminate (if ``terminate``) and fmi2FreeInstance of an fmpy slave. fmpy's
    ``freeInstance`` also unloads the slave's library; nothing may unload it again (a
    second ``dlclose`` of a freed link map corrupts the heap): this is the one way the
    tests close an fmpy slave."""
    try:
        if terminate:
            slave.terminate()
    finally:
        slave.freeInstance()


def unload_library(slave) -> None:
    """Unload the library of an fmpy slave whose instance was never made, or was freed
    through the raw FMI function (not ``freeInstance``): once, as :func:`close_slave` does."""
    slave.freeLibrary()


def fmpy_callbacks(callbacks):
    """The master's FMI 2.0 callback structure as fmpy's type (the same layout, the
    same memory, which it keeps alive), for fmpy's ``FMU2Slave.instantiate``."""
    from fmpy.fmi2 import fmi2CallbackFunctions

    return fmi2CallbackFunctions.from_buffer(callbacks)


class Instance:
    """One FMU instance driven directly through fmpy, its log messages collected."""

    def __init__(self, fmu: Path, name: str = "inst"):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        from puma_cosim.master import fmi_callbacks

        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.log: list[tuple[str, str]] = []
        self.callbacks = fmpy_callbacks(fmi_callbacks(lambda inst, status, cat, text:
                                                      self.log.append((status, text))))
        self.unzipdir = extract(str(fmu))
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=True)

    def start(self, start_values: dict[str, float] | None = None, t0: float = 0.0):
        self.slave.setupExperiment(startTime=t0)
        self.slave.enterInitializationMode()
        self.set(start_values or {})
        self.slave.exitInitializationMode()
        return self

    def set(self, values: dict[str, float]) -> None:
        reals = {k: v for k, v in values.items() if self.type[k] == "Real"}
        integers = {k: v for k, v in values.items() if self.type[k] == "Integer"}
        booleans = {k: v for k, v in values.items() if self.type[k] == "Boolean"}
        if booleans:
            self.slave.setBoolean([self.vr[k] for k in booleans], list(booleans.values()))
        if reals:
            self.slave.setReal([self.vr[k] for k in reals], list(reals.values()))
        if integers:
            self.slave.setInteger([self.vr[k] for k in integers], list(integers.values()))

    def get(self, names: list[str]) -> list[float]:
        return self.slave.getReal([self.vr[k] for k in names])

    def close(self) -> None:
        try:
            close_slave(self.slave)
        finally:
            shutil.rmtree(self.unzipdir, ignore_errors=True)
