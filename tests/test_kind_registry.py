"""The neuron kinds' table as a checked registry (snncompile.ir.neurons.register and
snncompile.ir.kind_contract): a kind breaking the contract every consumer relies on is refused
when it is registered, by name and with the reason; the shipped kinds pass it."""

from dataclasses import replace

import pytest

from snncompile.cbuild import compiler
from snncompile.ir import kind_contract, neurons
from snncompile.ir.neurons import LIF_KIND, CStep, KindError, register


def _fresh(**changes):
    """LIF's entry for new ops (frozen dataclass subclasses), with `changes`."""
    from dataclasses import dataclass

    ops = {"float_op": dataclass(frozen=True)(type("TestLIF", (neurons.LIF,), {})),
           "int_op": dataclass(frozen=True)(type("TestIntLIF", (neurons.IntLIF,), {}))}
    return replace(LIF_KIND, name="test-lif", **{**ops, **changes})


def test_the_shipped_kinds_meet_the_contract():
    assert list(neurons.KINDS) == ["lif", "cuba-lif", "floor-lif", "multispike-lif"]
    for kind in neurons.KINDS.values():
        assert kind_contract.violation(kind) is None, kind.name


def test_a_kind_whose_c_template_does_not_compile_is_refused_with_the_compilers_reason():
    if compiler() is None:
        pytest.skip("no C compiler: gcc (apt package gcc) checks the C templates")
    bad = _fresh(c_int=CStep("snn_no_such_step(&mem_{n}[i], current, {decay})"))
    with pytest.raises(KindError, match=r"neuron kind 'test-lif': its integer C step does not "
                                        r"compile alone: .*snn_no_such_step"):
        register(bad)
    assert "test-lif" not in neurons.KINDS  # nothing half-registered
    broken = _fresh(c_float=CStep("snn_float_step(&mem_{n}[i]", definition="int x = ;"))
    with pytest.raises(KindError, match="its float C step does not compile alone: .*error"):
        register(broken)


@pytest.mark.parametrize("changes, reason", [
    ({"c_int": CStep("snn_lif_step32(&mem_{n}[i], {no_such_field})")},
     "a C step names 'no_such_field', which its op has no scalar field of"),
    ({"int_reset_timing": "sometimes"}, "int_reset_timing 'sometimes' is not one of"),
    ({"int_compare": "=="}, "int_compare '==' is not one of"),
])
def test_a_kind_breaking_the_contract_is_refused_by_name(changes, reason):
    with pytest.raises(KindError, match=f"neuron kind 'test-lif': {reason}"):
        register(_fresh(**changes))


def test_ops_without_the_states_every_consumer_reads_are_refused():
    from dataclasses import dataclass

    from snncompile.ir.op_base import Traits

    stateless = dataclass(frozen=True)(type("NoStateIntLIF", (neurons.IntLIF,), {
        "traits": Traits(timing="cycle", neurons=True, integer=True, state=("s",))}))
    with pytest.raises(KindError, match="NoStateIntLIF keeps no state 'v'"):
        register(_fresh(int_op=stateless))


def test_a_name_or_an_op_registered_twice_is_refused():
    with pytest.raises(KindError, match="'lif': a kind of that name is registered"):
        register(LIF_KIND)
    with pytest.raises(KindError, match="LIF, IntLIF already belong to kind 'lif'"):
        register(replace(LIF_KIND, name="lif-again"))
