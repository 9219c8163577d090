"""A small FMI host on fmpy, run as a script under any Python (the other versions' fmpy too).

``python fmi_driver.py ACTION JSON``; prints one JSON line. Actions:

- ``run``: instances ``[[fmu, name], ...]`` stepped together ``steps`` times by ``h``; every
  input Real set to ``0.1 * (k + 1)`` before step k (NaN at step ``nan_at``, if given),
  every output read after it; answers ``{name: [hex floats]}`` (and the messages, and
  the exception of a refused step).
- ``states``: one instance; the outputs after stepping from a state saved at step 3,
  restored, serialized and deserialized: ``{"direct": [...], "restored": [...],
  "deserialized": [...]}``.
- ``kill-child``: one instance stepped twice, its child process killed (SIGKILL), then
  one more step: answers the exception and the messages.
- ``hang``: one instance stepped forever after printing its child pids; on Ctrl-C
  (SIGINT: the whole process group gets it) one more step, whose outputs it prints.
"""
import json
import math
import os
import signal
import sys

from ctypes import byref

from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.logging import addLoggerProxy


def children() -> list[int]:
    pids = []
    for task in os.listdir("/proc/self/task"):
        with open(f"/proc/self/task/{task}/children") as f:
            pids += [int(p) for p in f.read().split()]
    return pids


class Instance:
    def __init__(self, fmu: str, name: str, messages: list):
        md = read_model_description(fmu)
        self.inputs = [v.valueReference for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
        self.outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)

        def log(env, instance, status, category, message):
            messages.append(f"{instance.decode()}[{status}] {message.decode()}")

        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self.callbacks))        # formats the variadic message
        self.slave.instantiate(callbacks=self.callbacks, loggingOn=False)
        self.slave.setupExperiment(startTime=0.0)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()

    def step(self, k: int, h: float, value: float) -> list[str]:
        if self.inputs:
            self.slave.setReal(self.inputs, [value] * len(self.inputs))
        self.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        return [x.hex() for x in self.slave.getReal(self.outputs)]


def run(args: dict) -> dict:
    messages: list = []
    made = {name: Instance(fmu, name, messages) for fmu, name in args["instances"]}
    out = {name: [] for name in made}
    try:
        for k in range(args["steps"]):
            value = math.nan if k == args.get("nan_at") else 0.1 * (k + 1)
            for name, inst in made.items():
                out[name] += inst.step(k, args["h"], value)
    except Exception as error:            # fmpy's FMICallException: a refused call
        out["error"] = str(error)
    out["messages"] = messages
    out["children"] = len(children())
    return out


def states(args: dict) -> dict:
    inst = Instance(args["fmu"], "states", [])
    s, h = inst.slave, args["h"]
    for k in range(3):
        inst.step(k, h, 0.5)
    saved = s.getFMUstate()
    blob = s.serializeFMUstate(saved)
    direct = [inst.step(k, h, 0.5) for k in range(3, 6)]
    s.setFMUstate(saved)
    restored = [inst.step(k, h, 0.5) for k in range(3, 6)]
    s.setFMUstate(s.deSerializeFMUstate(blob))
    deserialized = [inst.step(k, h, 0.5) for k in range(3, 6)]
    s.freeFMUstate(saved)
    return {"direct": direct, "restored": restored, "deserialized": deserialized}


def kill_child(args: dict) -> dict:
    messages: list = []
    inst = Instance(args["fmu"], "victim", messages)
    for k in range(2):
        inst.step(k, args["h"], 0.5)
    (pid,) = children()
    os.kill(pid, signal.SIGKILL)
    try:
        inst.step(2, args["h"], 0.5)
        error = None
    except Exception as e:
        error = str(e)
    inst.slave.freeInstance()
    return {"pid": pid, "error": error, "messages": messages}


def hang(args: dict) -> None:
    inst = Instance(args["fmu"], "hanging", [])
    inst.step(0, args["h"], 0.5)
    print(json.dumps({"host": os.getpid(), "children": children()}), flush=True)
    k = 1
    try:
        while True:
            inst.step(k, args["h"], 0.5)
            k += 1
    except KeyboardInterrupt:
        print(json.dumps({"after_interrupt": inst.step(k + 1, args["h"], 0.5)}), flush=True)


if __name__ == "__main__":
    action, arguments = sys.argv[1], json.loads(sys.argv[2])
    result = {"run": run, "states": states, "kill-child": kill_child, "hang": hang}[action](arguments)
    print(json.dumps(result))
