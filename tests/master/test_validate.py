"""Validation reports every problem of a system at once, each naming instance.variable."""
import pytest

from puma_cosim.master import Simulation, SimulationError
from puma_cosim.master.ssp import Connection, System
from puma_cosim.master.validate import ERROR, WARNING, validate


def test_a_valid_chain_has_no_errors_and_no_warnings(tiny_fmus):
    system = System({"src": tiny_fmus["Counter"], "a": tiny_fmus["Affine"]}, (Connection("src", "y", "a", "u"),),
                    {"a": {"k": 2.0}})
    assert validate(system) == []


def test_every_problem_is_reported_at_once(tiny_fmus):
    system = System(
        {"src": tiny_fmus["Counter"], "a1": tiny_fmus["Affine"], "a2": tiny_fmus["Affine"], "f": tiny_fmus["Faulty"]},
        (Connection("src", "y", "a1", "u"),
         Connection("a1", "y", "a1", "u"),          # second driver of a1.u
         Connection("sr", "y", "a2", "u"),          # unknown instance
         Connection("a1", "yy", "a2", "c"),         # unknown connector, parameter as target
         Connection("src", "n", "f", "u"),          # Integer -> Real
         Connection("a1", "y", "a2", "y"),          # output to output
         Connection("a2", "u", "f", "u")),          # input as source (and f.u twice)
        {"a2": {"kk": 1.0, "c": "one"}, "src": {"y": 2.0}})
    problems = validate(system, overrides={"f.call_log": 3})
    messages = [p.message for p in problems if p.severity == ERROR]
    expected = [
        "input a1.u has 2 drivers: src.y, a1.y",
        "connection source 'sr.y': unknown instance 'sr' (did you mean 'src'?)",
        "connection source 'a1.yy': instance 'a1' has no variable 'yy' (did you mean 'y'?)",
        "connection a1.yy -> a2.c: target is a parameter, not an input (a2.c)",
        "connection src.n -> f.u: type mismatch, src.n is Integer but f.u is Real",
        "connection a1.y -> a2.y: output connected to output (a2.y)",
        "connection a2.u -> f.u: source a2.u is an input, not an output",
        "input f.u has 2 drivers: src.n, a2.u",
        "start value 'a2.kk': instance 'a2' has no variable 'kk' (did you mean 'k'?)",
        "start value for a2.c: 'one' does not fit type Real",
        "start value for src.y: a variable of causality output cannot be set",
        "override for f.call_log: 3 does not fit type String",
    ]
    for text in expected:
        assert text in messages, text
    assert len(messages) == len(expected)
    assert [p.message for p in problems if p.severity == WARNING] == []  # every input is driven


def test_unconnected_input_is_a_warning(tiny_fmus):
    problems = validate(System({"a": tiny_fmus["Affine"]}))
    assert [(p.severity, p.message) for p in problems] == [
        (WARNING, "input a.u is not connected; it keeps its start value")]


def test_simulation_refuses_an_invalid_system_listing_all_errors(tiny_fmus):
    system = System({"a": tiny_fmus["Affine"]}, (Connection("a", "z", "b", "u"),))
    with pytest.raises(SimulationError) as info:
        Simulation(system, 0.1, 1.0)
    text = str(info.value)
    assert "'a.z': instance 'a' has no variable 'z'" in text
    assert "'b.u': unknown instance 'b'" in text
