"""The conformance suite: every case on every registered backend, through the uniform run();
the chip simulator's two engines (C kernel, Python model) on their own, in both timings."""

import numpy as np
import pytest

from snncompile import backends
from snncompile.backends.loihi import profile_of
from snncompile.backends.loihi.sim import Simulator
from snncompile.errors import SnnCompileError
from snncompile.ir import ops
from snncompile.ir.lint import verify
from tests.conformance.cases import CASES, CONV_CASES, HARDWARE_CASES, INT_CASES, STREAM_CASES
from tests.conformance.exclusions import EXCLUDED

PAIRS = [(b, c) for b in backends.BACKENDS for c in CASES if (b, c.kind) not in EXCLUDED]
ENGINES = ("kernel", "model")


def test_every_backend_runs_cases_and_every_case_runs_somewhere():
    assert {b for b, _ in PAIRS} == set(backends.BACKENDS)
    assert {c.name for _, c in PAIRS} == {c.name for c in CASES}


def _per_neuron(trace: np.ndarray, expected: list) -> list:
    """The recorded (cycles, batch, neurons) trace of observation 0 in the case's shape: one
    list over cycles (one neuron) or one list per neuron."""
    if isinstance(expected[0], list):
        return trace[:, 0, :].T.tolist()
    return trace[:, 0, 0].tolist()


def _check(result, case) -> None:
    assert result.outputs[0].tolist() == pytest.approx(list(case.outputs), abs=1e-7)
    for node, expected in case.spikes.items():
        assert _per_neuron(result.spikes[node], expected) == expected, node
    for node, expected in case.membranes.items():
        assert _per_neuron(result.membranes[node], expected) == expected, node


@pytest.mark.parametrize("backend,case", PAIRS, ids=[f"{b}-{c.name}" for b, c in PAIRS])
def test_case(backend, case):
    graph = verify(case.build())
    _check(backends.run(backend, graph, np.array([case.obs]), record=("spikes", "membranes")),
           case)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("case", INT_CASES, ids=[c.name for c in INT_CASES])
def test_both_chip_engines_meet_every_integer_case(case, engine):
    """The C kernel itself (spikes and membranes recorded from it) and the Python model; a
    neuron kind without a kernel row runs its C template in the kernel (chip_kinds.h)."""
    graph = verify(case.build())
    sim = Simulator(graph, profile_of(graph))
    _check(sim.run(np.array([case.obs]), ("spikes", "membranes"), engine=engine), case)


INT_CONV_CASES = [c for c in CONV_CASES if c.integer]


@pytest.mark.parametrize("case", INT_CONV_CASES, ids=[c.name for c in INT_CONV_CASES])
def test_both_chip_engines_meet_the_integer_conv_cases(case):
    """Sparse synapses (a convolution's taps, a pool folded in) in the C kernel; graded
    spikes run in the Python model only, and the kernel says so by node."""
    graph = verify(case.build())
    sim = Simulator(graph, profile_of(graph))
    _check(sim.run(np.array([case.obs]), ("spikes", "membranes"), engine="model"), case)
    if sim.kernel is None:
        assert sim.kernel_reason == "ms: graded spikes (spike counts) run in the Python model"
        return
    _check(sim.run(np.array([case.obs]), ("spikes", "membranes"), engine="kernel"), case)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("window", sorted(HARDWARE_CASES))
def test_hardware_timing_meets_the_hand_computed_case(window, engine):
    case = HARDWARE_CASES[window]
    graph = verify(case.build())
    sim = Simulator(graph, profile_of(graph), timing="hardware", window=window)
    _check(sim.run(np.array([case.obs]), ("spikes", "membranes"), engine=engine), case)


STREAM_PAIRS = [(b, c) for b in backends.BACKENDS for c in STREAM_CASES
                if (b, c.kind) not in EXCLUDED]


def test_every_backend_runs_streams():
    assert {b for b, _ in STREAM_PAIRS} == set(backends.BACKENDS)


@pytest.mark.parametrize("backend,case", STREAM_PAIRS,
                         ids=[f"{b}-{c.name}" for b, c in STREAM_PAIRS])
def test_stream_case(backend, case):
    """One stream (1, T, in): outputs per step, and, where the backend records a stream's
    trace (all but c), spikes and membranes over the T x C cycles."""
    graph = verify(case.build())
    record = () if backend == "c" else ("spikes", "membranes")
    result = backends.run(backend, graph, np.array([case.obs]), record=record)
    assert result.outputs.shape == (1, len(case.obs), len(case.outputs[0]))
    assert result.outputs[0].tolist() == [pytest.approx(list(row), abs=1e-7)
                                          for row in case.outputs]
    for node, expected in (case.spikes.items() if record else ()):
        assert _per_neuron(result.spikes[node], expected) == expected, node
    for node, expected in (case.membranes.items() if record else ()):
        assert _per_neuron(result.membranes[node], expected) == expected, node


def _on_host(case) -> bool:
    """A graph with a leaky integrator: the chip model runs it on the host inside the
    timestep loop, which the C kernel does not (the Python model does)."""
    graph = case.build()
    return any(isinstance(graph.op(n), ops.IntLI) for n in graph.nodes())


KERNEL_STREAMS = [c for c in STREAM_CASES if c.integer and not _on_host(c)]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("case", KERNEL_STREAMS, ids=[c.name for c in KERNEL_STREAMS])
def test_both_chip_engines_carry_a_stream(case, engine):
    graph = verify(case.build())
    sim = Simulator(graph, profile_of(graph))
    result = sim.run(np.array([case.obs]), ("spikes", "membranes"), engine=engine)
    assert result.outputs[0].tolist() == [list(row) for row in case.outputs]
    for node, expected in case.spikes.items():
        assert _per_neuron(result.spikes[node], expected) == expected, node
    for node, expected in case.membranes.items():
        assert _per_neuron(result.membranes[node], expected) == expected, node


@pytest.mark.parametrize("case", [c for c in CASES + STREAM_CASES if c.integer and _on_host(c)],
                         ids=lambda c: c.name)
def test_the_chip_kernel_refuses_a_host_integrator_by_name_and_the_model_runs_it(case):
    sim = Simulator(verify(case.build()), profile_of(case.build()))
    with pytest.raises(SnnCompileError, match="fc_li: a host op inside the timestep loop"):
        sim.run(np.array([case.obs]), (), engine="kernel")
    assert sim.run(np.array([case.obs]), (), engine="auto").outputs is not None


# what an excluded backend's one-line refusal says
REFUSALS = {"float": "integer graph", "int8-ann": "no form on the chip or its host"}


@pytest.mark.parametrize("kind", sorted({k for _, k in EXCLUDED}))
def test_excluded_pairs_fail_loudly_not_silently(kind):
    case = next(c for c in CASES if c.kind == kind)
    for backend in [b for b, k in EXCLUDED if k == kind]:
        with pytest.raises(SnnCompileError, match=REFUSALS[kind]):
            backends.run(backend, verify(case.build()), np.array([case.obs]))


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("timing, window, synops, spikes", [("aligned", "extend", 3, 5),
                                                            ("hardware", "truncate", 3, 4),
                                                            ("hardware", "extend", 4, 6)])
def test_every_spike_sent_is_booked_its_synaptic_ops(timing, window, synops, spikes, engine):
    """Hand-computed on int_two_layers: layer 1 spikes in every timestep (3 in aligned timing
    and truncate, 4 when the window extends by one), each spike one synaptic op on the single
    neuron of layer 2. Hardware timing books them when sent, as Loihi (and SANA-FE) does: the
    spike of the last timestep is never delivered, its synaptic work is still done. Spikes:
    layer 2 fires at t = 0, 2 (aligned), t = 1 (truncate), t = 1, 3 (extend)."""
    graph = verify(HARDWARE_CASES["extend"].build())
    sim = Simulator(graph, profile_of(graph), timing=timing, window=window)
    result = sim.run(np.array([HARDWARE_CASES["extend"].obs]), (), engine=engine)
    assert result.hardware["total"]["synaptic_ops"] == synops
    assert result.hardware["total"]["spikes"] == spikes
