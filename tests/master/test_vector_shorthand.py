"""A start value naming a vector of scalars ``x[1..n]`` by ``x`` sets every element
(``puma_cosim.master.variables.vector_shorthand``; ``--set controller.scale_max=100``)."""
from types import SimpleNamespace

from puma_cosim.master.arrays import Element
from puma_cosim.master.model_description import ModelVariable
from puma_cosim.master.variables import vector_shorthand


def description(*names, arrays=()):
    variables = [ModelVariable(name=n) for n in names]
    for base, n in arrays:
        whole = ModelVariable(name=base)
        variables += [Element(name=f"{base}[{k}]", array=whole, offset=k - 1)
                      for k in range(1, n + 1)]
    return SimpleNamespace(modelVariables=variables)


MDS = {"c": description("k", "x[1]", "x[2]", "x[3]", "y[2]", "z", "z[1]",
                        arrays=[("u", 2)])}


def test_the_name_of_a_vector_sets_each_element():
    assert vector_shorthand({"c.x": 5.0, "c.k": 1.0}, MDS) == {
        "c.x[1]": 5.0, "c.x[2]": 5.0, "c.x[3]": 5.0, "c.k": 1.0}


def test_an_element_given_by_its_own_name_keeps_its_value_in_either_order():
    for given in ({"c.x": 5.0, "c.x[3]": 2.0}, {"c.x[3]": 2.0, "c.x": 5.0}):
        assert vector_shorthand(given, MDS) == {"c.x[1]": 5.0, "c.x[2]": 5.0, "c.x[3]": 2.0}


def test_what_is_not_a_vector_of_scalars_is_left_for_validation_to_judge():
    given = {"c.z": 1.0, "c.y": 2.0, "c.u": 3.0, "c.nope": 4.0, "d.x": 5.0}
    # z is a variable itself; y has no y[1]; u is an FMI 3.0 array (named by its elements);
    # unknown names and instances pass unchanged
    assert vector_shorthand(given, MDS) == given
