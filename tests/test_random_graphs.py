"""Random integer graphs at their edges, against numpy-int (the oracle: fixedpoint.py run by
the reference backend): through quantize, place and emit-c into a C program built with every
sanitizer, and through the chip simulator's C kernel (spikes and membranes recorded from it).

Graphs: tests/graphs.random_float_case (1-3 layers of 1-257 neurons of every registered
one-bit neuron kind the target runs: lif, cuba-lif, floor-lif; both resets, recurrence over
delays 1-3, feed-forward inputs over delays 1-2, a second input skipping a layer, weights from
1e-3 to 1e3 with outliers, 1-64 cycles, for loihi1, loihi2, spinnaker2 or cortex-m7).
Observations: tests/graphs.extreme_observations (up to 1e8 times the calibration range, +-inf,
NaN). A graph whose numbers a target cannot express is refused
with a one-line error naming the node (so is one whose weights exceed the target's memory); at
least MIN_GRAPHS must compile. Convolutional graphs: tests/graphs.random_conv_case (event
counts through 1-2 Conv2d of random geometry into LIF or multi-spike neurons, SumPool2d,
Flatten, Dense; cortex-m7), every one compiles, observations up to 1e6 events, +-inf, NaN."""

import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from snncompile.backends import numpy_ref
from snncompile.backends.c.emit import emit_c
from snncompile.backends.c.host import RUNTIME, write_sources
from snncompile.backends.loihi.sim import Simulator
from snncompile.integer.placement import PlacementError, place
from snncompile.integer.quantize import QuantizationError, quantize
from snncompile.integer.targets import get_profile
from tests.graphs import extreme_events, extreme_observations, random_conv_case, random_float_case

SEEDS = range(90)
MIN_GRAPHS = 50
CONV_SEEDS = range(20)
SANITIZE = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffp-contract=off",
            "-fsanitize=undefined,address,float-cast-overflow", "-fno-sanitize-recover=all"]
MAIN = ('#include <stdio.h>\n#include "snn_policy.h"\n'
        'int main(void) {\n    const int mismatches = snn_policy_selftest();\n'
        '    printf("%d\\n", mismatches);\n    return mismatches != 0;\n}\n')
CC = shutil.which("gcc") or shutil.which("cc")


def _compiled(seed: int):
    graph, target, allow, calibration = random_float_case(seed)
    profile = get_profile(target)
    with np.errstate(all="ignore"):
        int_graph = place(quantize(graph, profile, calibration, allow)[0], profile)
    return int_graph, extreme_observations(calibration, seed)


@pytest.fixture(scope="module")
def cases():
    """{seed: (integer graph, observations)} of the graphs that compile; refusals listed."""
    compiled, refused = {}, {}
    for seed in SEEDS:
        try:
            compiled[seed] = _compiled(seed)
        except (QuantizationError, PlacementError) as err:
            refused[seed] = str(err)
    return compiled, refused


def test_enough_random_graphs_compile_and_refusals_name_the_node(cases):
    compiled, refused = cases
    assert len(compiled) >= MIN_GRAPHS, f"{len(compiled)} of {len(SEEDS)} compiled"
    for message in refused.values():
        assert message.startswith("node '") and "\n" not in message


def _build_and_run(folder: Path, graph, obs: np.ndarray) -> tuple[int, str]:
    obs32 = obs.astype(np.float32)
    with np.errstate(all="ignore"):
        expected = numpy_ref.run(graph, obs32.astype(np.float64)).outputs
    write_sources(emit_c(graph, obs32, expected), folder)
    (folder / "main.c").write_text(MAIN)
    build = subprocess.run([CC, *SANITIZE, f"-I{folder}", f"-I{RUNTIME}", str(folder / "main.c"),
                            str(folder / "snn_policy.c"), "-lm", "-o", str(folder / "selftest")],
                           capture_output=True, text=True)
    if build.returncode:
        return -1, build.stderr.strip()[:400]
    run = subprocess.run([str(folder / "selftest")], capture_output=True, text=True, timeout=120)
    return run.returncode, (run.stdout + run.stderr).strip()[:400]


@pytest.mark.skipif(CC is None, reason="needs a C compiler (package gcc)")
def test_random_graphs_in_sanitized_c_are_bit_exact_with_numpy_int(cases, tmp_path):
    """Every compiled graph's self-test (the extreme observations, numpy-int's actions) built
    with -fsanitize=undefined,address,float-cast-overflow -fno-sanitize-recover=all under
    -Wall -Wextra -pedantic -Werror: it builds, runs clean and matches bit for bit."""
    compiled, _ = cases
    with ThreadPoolExecutor(max_workers=2) as pool:
        outcomes = dict(zip(compiled, pool.map(
            lambda seed: _build_and_run(tmp_path / f"g{seed}", *compiled[seed]), compiled)))
    failed = {seed: text for seed, (code, text) in outcomes.items() if code != 0}
    assert not failed, f"{len(failed)} of {len(compiled)} graphs failed: {failed}"


@pytest.fixture(scope="module")
def conv_cases():
    """{seed: (integer graph, observations)}: every random convolutional graph compiles."""
    profile, compiled = get_profile("cortex-m7"), {}
    for seed in CONV_SEEDS:
        graph, calibration = random_conv_case(seed)
        int_graph = place(quantize(graph, profile, calibration, {})[0], profile)
        compiled[seed] = (int_graph, extreme_events(calibration, seed))
    return compiled


@pytest.mark.skipif(CC is None, reason="needs a C compiler (package gcc)")
def test_random_conv_graphs_in_sanitized_c_are_bit_exact_with_numpy_int(conv_cases, tmp_path):
    """The event-driven convolutions, window sums and spike counts of the emitted C, under
    the sanitizers, against numpy-int's actions on the extreme event counts."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        outcomes = dict(zip(conv_cases, pool.map(
            lambda seed: _build_and_run(tmp_path / f"c{seed}", *conv_cases[seed]), conv_cases)))
    failed = {seed: text for seed, (code, text) in outcomes.items() if code != 0}
    assert not failed, f"{len(failed)} of {len(conv_cases)} graphs failed: {failed}"
    kinds = {type(g.op(n)).__name__ for g, _ in conv_cases.values() for n in g.nodes()}
    assert {"IntConv2d", "IntSumPool2d", "IntMultiSpikeLIF", "IntLIF"} <= kinds
    spiking = sum(numpy_ref.run(g, obs[:8]).outputs.any() for g, obs in conv_cases.values())
    assert spiking >= len(conv_cases) * 3 // 5  # most of them fire at their output


def _on_the_chip(graph):
    """The graph on a simulated chip: as placed for its mesh target; an MCU graph (32-bit
    states, int8 weights) placed for loihi2, where the kernel runs the same integer ops."""
    from snncompile.integer.targets import mesh_chips

    if graph.attrs["target"] in mesh_chips():
        return graph, graph.attrs["target"]
    attrs = {k: v for k, v in graph.attrs.items() if k not in ("target", "placement")}
    return place(graph.map_ops(lambda name, op: op, attrs), get_profile("loihi2")), "loihi2"


# what the kernel does not run, by design: the Python model runs those graphs
KERNEL_REFUSES = ("weights wider than 8 bits",)  # spinnaker2's 16-bit weights


def test_random_graphs_on_the_chip_kernel_are_bit_exact_with_numpy_int(cases):
    """Outputs, spikes and membranes of every cycle recorded from the C kernel itself (from
    the Python model where the kernel refuses a graph for a reason of KERNEL_REFUSES)."""
    compiled, _ = cases
    record = ("spikes", "membranes")
    for seed, (graph, obs) in compiled.items():
        chip_graph, target = _on_the_chip(graph)
        simulator = Simulator(chip_graph, target)
        engine = "kernel" if simulator.kernel is not None else "model"
        assert engine == "kernel" or simulator.kernel_reason.endswith(KERNEL_REFUSES), \
            f"seed {seed}: {simulator.kernel_reason}"
        with np.errstate(all="ignore"):
            ours = simulator.run(obs, record, engine=engine)
            reference = numpy_ref.run(graph, obs, record=record)
        assert ours.outputs.tobytes() == reference.outputs.tobytes(), f"seed {seed}"
        for layer in graph.neuron_nodes():
            assert np.array_equal(ours.spikes[layer], reference.spikes[layer]), (seed, layer)
            assert np.array_equal(ours.membranes[layer], reference.membranes[layer]), \
                (seed, layer)


def test_every_registered_neuron_kind_is_drawn_and_compiled(cases, conv_cases):
    """The random graphs meet every kind of snncompile.ir.neurons.KINDS: the one-bit kinds in
    random_float_case's graphs that compile (tests/graphs.one_bit_kinds), the kinds firing
    counts in random_conv_case's: a kind added to the table is fuzzed without a test edit."""
    from snncompile.ir.neurons import KINDS

    compiled, _ = cases
    met = {type(g.op(n)) for g, _ in [*compiled.values(), *conv_cases.values()]
           for n in g.nodes()}
    missing = [name for name, kind in KINDS.items() if kind.int_op not in met]
    assert not missing, f"no compiled random graph has neurons of kind {missing}"
