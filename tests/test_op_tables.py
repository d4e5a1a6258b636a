"""Every op of snncompile.ir.ops.OP_CLASSES against every consumer's dispatch table, and every
registered neuron kind against the mappings of the Lava export and the SANA-FE bridge (fields
of the kind's entry): each is in the table or excluded here with the reason, so that a new op
(or kind) no consumer handles fails this test by name instead of a user's graph later. An
exclusion whose op or kind the table now handles is stale and fails too."""

import pytest

from snncompile.backends import numpy_ref
from snncompile.backends.c import emit
from snncompile.backends.loihi import sim
from snncompile.integer import quantize, quantize_int8
from snncompile.ir import neurons, nir_io, ops
from snncompile.ir.neurons import KINDS

# consumer: (its dispatch table, [(which ops, why the consumer has no entry for them)])
FLOAT_ONLY = (lambda op: not op.traits.integer and not op.traits.role,
              "a float op: the chip runs integer graphs (quantize for a mesh profile first)")
INT8 = (lambda op: op.__name__.startswith("Int8"), "an int8 ANN op: the int8 ANN is for the "
        "MCU (the chip runs spiking graphs)")
TABLES = {
    "numpy_ref.EVAL (the reference backend)": (numpy_ref.EVAL, []),
    "c.emit.EMITTERS (the C backend)": (emit.EMITTERS, [
        (lambda op: op is ops.Input, "the graph's input is the C step function's argument: "
                                     "no code of its own")]),
    "quantize.BUILDERS (float graph -> integer graph)": (quantize.BUILDERS, [
        (lambda op: op.traits.integer, "already integer: the quantizer takes float graphs"),
        (lambda op: op is ops.ReLU, "an ANN's activation: ANNs quantize to int8 "
                                    "(quantize_int8), the spiking quantizer refuses them")]),
    "quantize_int8.BUILDERS (float ANN -> int8 ANN)": (quantize_int8.BUILDERS, [
        (lambda op: op.traits.integer, "already integer: the int8 quantizer takes float ANNs"),
        (lambda op: op.traits.neurons or op.traits.state or op.traits.timing == "readout",
         "a spiking or stateful op: the int8 scheme (TFLite / CMSIS-NN) is for ANNs"),
        (lambda op: op in (ops.Conv2d, ops.SumPool2d, ops.Flatten),
         "convolutional int8 ANNs are not built: the int8 path takes Input, Dense, ReLU, "
         "Output (its refusal names the node)")]),
    "loihi.sim HOST_OPS | CHIP_OPS (the chip model)": ({**sim.HOST_OPS, **sim.CHIP_OPS},
                                                       [FLOAT_ONLY, INT8]),
    "nir_io exporters (NIR export)": (nir_io._nir_exporters(), [
        (lambda op: op.traits.integer, "an integer (or host) op of a target's graph: NIR "
                                       "carries the float network, export the float graph"),
        (lambda op: op is ops.ReLU, "NIR has no ReLU primitive: ANNs are not NIR's"),
        (lambda op: op is neurons.FloorLIF, "a membrane floored at 0 is no NIR neuron: the "
                                            "export refuses it by node")]),
}

# kind mapping: (the field, [(kinds, why the consumer has no mapping for them)])
KIND_MAPPINGS = {
    "lava (the Lava export's LIF process)": ("lava", [
        ({"floor-lif"}, "Lava's LIF has no floor on its membrane"),
        ({"multispike-lif"}, "Lava's LIF sends one spike a timestep, not a count")]),
    "sanafe (the SANA-FE bridge's leaky_integrate_fire soma)": ("sanafe", [
        ({"cuba-lif"}, "the bridge maps the one-compartment soma; a current-based layer "
                       "needs SANA-FE's dendrite model, not built"),
        ({"floor-lif"}, "SANA-FE's soma has no floor on its membrane"),
        ({"multispike-lif"}, "SANA-FE's soma sends one spike a timestep, not a count")]),
}


@pytest.mark.parametrize("consumer", list(TABLES))
def test_every_op_is_in_each_consumer_table_or_excluded_with_a_reason(consumer):
    table, exclusions = TABLES[consumer]
    unhandled = [op.__name__ for op in ops.OP_CLASSES if op not in table
                 and not any(applies(op) for applies, _ in exclusions)]
    assert not unhandled, f"{consumer} has no entry and no exclusion for {unhandled}"
    for applies, reason in exclusions:
        stale = [op.__name__ for op in ops.OP_CLASSES if applies(op) and op in table]
        assert not stale, f"{consumer}: {stale} excluded ({reason}) but handled"


def test_every_registered_neuron_kind_has_its_ops_in_the_op_list():
    from snncompile.ir.neurons import KINDS

    for kind in KINDS.values():
        assert kind.float_op in ops.OP_CLASSES and kind.int_op in ops.OP_CLASSES, kind.name


@pytest.mark.parametrize("consumer", list(KIND_MAPPINGS))
def test_every_kind_has_each_consumer_mapping_or_a_reasoned_exclusion(consumer):
    field, exclusions = KIND_MAPPINGS[consumer]
    excluded = set().union(*(kinds for kinds, _ in exclusions))
    unmapped = [k for k, kind in KINDS.items() if getattr(kind, field) is None
                and k not in excluded]
    assert not unmapped, f"{consumer}: kinds {unmapped} have no mapping and no exclusion"
    stale = [k for k in excluded if k in KINDS and getattr(KINDS[k], field) is not None]
    assert not stale, f"{consumer}: {stale} excluded but mapped"


def test_the_lava_export_runs_the_kinds_its_mapping_names():
    from snncompile.backends.lava_export.network import LAVA_KINDS

    assert set(LAVA_KINDS) == {k for k, kind in KINDS.items() if kind.lava is not None}
