"""The Lava export (issue 20, item 6), checked in Lava itself: `snncompile lava` writes a
network that run_lava.py builds from Lava's standard processes (lava-nc 0.10: LIF, Dense,
DelayDense; fixed-point models, Loihi2SimCfg(select_tag="fixed_pt")) in the Python 3.10 venv
.venv-lava, and its spikes, currents u and voltages v at every timestep equal those of this
project's chip backend in hardware timing (Simulator(graph, target, timing="hardware"), both
engines), bit for bit.

How the timesteps align: Lava's timestep k + 1 (it counts from 1) is the simulator's timestep
k. Hardware timing delays every spike edge by one timestep, as Lava's Dense does (it sends at t
what it received at t - 1), and both run C + depth - 1 timesteps per control step (window
extend) from states at 0. What each side records:
- spikes: the same;
- v: Lava resets v to 0 within the timestep of a spike and records it after the reset; the
  graph's reset is delayed (the next timestep starts from 0) and the simulator records v
  before it. So Lava's v is the simulator's v where the neuron did not spike, and 0 where it
  did (the dynamics are the same: both go on from 0);
- u: Lava's LIF current. For an IntCubaLIF it is the simulator's state u. An IntLIF has no
  current of its own; the export gives Lava du + 1 = 4096, so Lava's u holds the timestep's
  spike-driven input, which is the simulator's synaptic currents minus their biases (the
  biases go into Lava's LIF bias). The simulator records spikes and v only, so u is read from
  its model engine as each layer steps (the private hook in _loihi_hardware).

Compared, each neuron at each timestep, for spikes, u and v (printed with -s; about a minute
on 2 cores, Lava's Var.get moving one number at a time): the shipped snn_c10 compiled for
loihi1 on 32 in-flight observations (12 timesteps x 192 neurons x 32 = 73,728
neuron-timesteps); a variant of it with an IntCubaLIF layer 2 and a recurrence over 2
timesteps (a DelayDense), 16 observations (36,864); the seeded random graphs of
tests/graphs.random_float_case that Lava's processes can express (7 of the 90 seeds: 25, 32,
47, 58, 63, 65, 87; 1 to 16 observations each, spread over calibration, up to 1e8 times its
range, +-inf and NaN: 43,857). 154,449 neuron-timesteps, no mismatch.
"""

import functools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from snncompile import api
from snncompile.backends.lava_export import LavaExportError, export, folder, lava_network
from snncompile.backends.lava_export.network import LAVA_KINDS
from snncompile.backends.loihi.sim import Simulator
from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.integer.placement import PlacementError, place
from snncompile.integer.quantize import QuantizationError, quantize
from snncompile.integer.targets import get_profile
from snncompile.ir import ops, serialize
from snncompile.ir.graph import Graph
from tests.graphs import extreme_observations, random_float_case, small_snn

ROOT = Path(__file__).resolve().parent.parent
LAVA_PYTHON = ROOT / ".venv-lava" / "bin" / "python"
SHIPPED = ROOT / "examples" / "policies" / "snn_c10.zip"
IN_FLIGHT = ROOT / "tests" / "golden" / "shipped_actions.npz"  # recorded flying the policy
# train --target loihi1 from the shipped policy, 4e7 steps (examples/training/snn_c10_loihi1)
TARGET_TRAINED = ROOT / "examples" / "policies" / "snn_c10_loihi1.zip"
RECORD = ("spikes", "membranes")
RANDOM_SEEDS = range(90)
ITEMS_PER_GRAPH = 20_000  # Lava's Var.get moves one number at a time: about 25,000 per second


@functools.cache
def lava_missing() -> str:
    """'' when .venv-lava runs lava-nc, else what is missing."""
    hint = "run `make .venv-lava/.installed`"
    if not LAVA_PYTHON.exists():
        return f"needs .venv-lava with lava-nc (Python 3.10); {hint}"
    probe = subprocess.run([str(LAVA_PYTHON), "-c", "import lava.proc.lif.process"],
                           capture_output=True, text=True)
    return "" if probe.returncode == 0 else f"needs lava-nc in .venv-lava; {hint}"


needs_lava = pytest.mark.skipif(bool(lava_missing()), reason=lava_missing() or "lava found")


@pytest.fixture(scope="module")
def shipped(tmp_path_factory) -> dict:
    """The shipped SNN C = 10 compiled by the CLI for loihi1 (reset to zero) and loihi2."""
    out = tmp_path_factory.mktemp("shipped")
    graphs = {"loihi1": out / "loihi1.snn", "loihi2": out / "loihi2.snn"}
    assert main(["compile", str(SHIPPED), "--target", "loihi1", "--allow-approx", "reset=zero",
                 "-o", str(graphs["loihi1"])]) == 0
    assert main(["compile", str(SHIPPED), "--target", "loihi2", "-o", str(graphs["loihi2"])]) == 0
    return graphs


# ---- the two sides ----


def run_in_lava(export_dir: Path) -> dict:
    """run_lava.py of an export, in Lava; its trace {"<layer>.spikes" | .u | .v: (T, B, N)}."""
    out = export_dir / "trace.npz"
    done = subprocess.run([str(LAVA_PYTHON), str(export_dir / "run_lava.py"), "--out", str(out)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    with np.load(out) as trace:
        return dict(trace)


def _u_of(sim: Simulator, name: str, step) -> np.ndarray:
    """What Lava's u holds: an IntCubaLIF's u; an IntLIF's synaptic currents less biases."""
    if "u" in sim.graph.op(name).traits.state:
        return step.state[name]["u"].copy()
    u = np.zeros_like(step.state[name]["v"])
    for edge, x in zip(sim.edges[name], sim.inputs(name, step)):
        if isinstance(sim.graph.op(edge.source), ops.IntDense):
            u += x - sim.graph.op(edge.source).bias
    return u


def _loihi_hardware(graph: Graph, obs: np.ndarray) -> dict:
    """{(layer, "spikes" | "v" | "u"): (T, B, N)} of the chip backend in hardware timing, from
    the Python model (u hooked in as each layer steps) and checked equal to the C kernel's."""
    sim = Simulator(graph, graph.attrs["target"], timing="hardware")
    currents = {name: [] for name in graph.neuron_nodes()}
    step_node = sim._on_chip

    def recording(name, step):
        spikes = step_node(name, step)
        if name in currents:
            currents[name].append(_u_of(sim, name, step))
        return spikes

    sim._on_chip = recording  # the instance's own: run() looks it up on the instance
    with np.errstate(all="ignore"):
        model = sim.run(obs, RECORD, engine="model")
        kernel = sim.run(obs, RECORD, engine="kernel") if sim.kernel is not None else model
    ours = {}
    for name in graph.neuron_nodes():
        assert np.array_equal(model.spikes[name], kernel.spikes[name]), name
        assert np.array_equal(model.membranes[name], kernel.membranes[name]), name
        ours[name, "spikes"] = model.spikes[name].astype(np.int64)
        ours[name, "v"], ours[name, "u"] = model.membranes[name], np.stack(currents[name])
    return ours


def assert_bit_exact(graph: Graph, obs: np.ndarray, trace: dict, label: str) -> int:
    """Lava's trace against the simulator's, every neuron at every timestep; returns how many
    neuron-timesteps were compared (each for spikes, u and v)."""
    ours = _loihi_hardware(graph, obs)
    compared = 0
    for name in graph.neuron_nodes():
        spikes = ours[name, "spikes"]
        expected = {"spikes": spikes, "u": ours[name, "u"],
                    "v": np.where(spikes == 1, 0, ours[name, "v"])}  # Lava's v: after reset
        for what, want in expected.items():
            got = trace[f"{name}.{what}"]
            assert got.shape == want.shape, (label, name, what, got.shape, want.shape)
            wrong = [tuple(int(i) for i in at) for at in np.argwhere(got != want)]
            assert not wrong, f"{label} {name}.{what}: {len(wrong)} mismatches, first at " \
                f"(timestep, observation, neuron) {wrong[0]}: Lava {got[wrong[0]]}, loihi " \
                f"backend {want[wrong[0]]}"
        compared += spikes.size
    return compared


# ---- the shipped policy ----


@needs_lava
def test_the_shipped_policy_for_loihi1_runs_bit_exact_in_lava(shipped, tmp_path):
    """snn_c10 for loihi1, exported by the CLI with 32 in-flight observations, run in Lava."""
    obs_path = tmp_path / "obs.npy"
    with np.load(IN_FLIGHT) as data:
        np.save(obs_path, data["snn_c10/obs"][::8])
    out = tmp_path / "lava"
    assert main(["lava", str(shipped["loihi1"]), "-o", str(out), "--obs", str(obs_path)]) == 0
    trace = run_in_lava(out)
    graph = serialize.load(shipped["loihi1"])
    compared = assert_bit_exact(graph, np.load(obs_path), trace, "snn_c10 loihi1")
    spikes = sum(int(trace[f"{n}.spikes"].sum()) for n in graph.neuron_nodes())
    print(f"\nsnn_c10 loihi1: {int(trace['timesteps'])} timesteps x 192 neurons x 32 "
          f"observations = {compared:,} neuron-timesteps bit-exact in Lava ({spikes:,} spikes)")
    assert compared == 12 * 192 * 32 and spikes > 0


def _cuba_with_delayed_recurrence(graph: Graph) -> Graph:
    """The shipped loihi1 graph with layer 2 an IntCubaLIF (its synapses unbiased: Lava's bias
    enters v, the graph's synaptic bias u) and a recurrence into it over 2 timesteps."""
    rng = np.random.default_rng(0)
    attrs = {k: v for k, v in graph.attrs.items() if k != "placement"}
    variant = Graph(attrs)
    for name in graph.nodes():
        op = graph.op(name)
        if name == "fc2":
            op = ops.IntDense(op.weight, np.zeros_like(op.bias), op.shift, op.current_bits)
        elif name == "lif2":
            op = ops.IntCubaLIF(op.threshold, 1024, op.decay, "zero", 24, 24)
        variant.add(name, op, [(e.source, e.delay) for e in graph.input_edges(name)])
    weight = rng.integers(-20, 21, (64, 64)).astype(np.int8)
    variant.add("rec2", ops.IntDense(weight, np.zeros(64, np.int64), 6, 24), [("lif2", 2)])
    variant.connect("rec2", "lif2")
    return place(variant, get_profile("loihi1"))


def exported_policy(export_dir: Path):
    """The export's own policy.py (host part and head), imported from the folder."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"policy_{abs(hash(export_dir))}",
                                                  export_dir / "policy.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.ExportedPolicy(export_dir)


def simulator_trace(graph: Graph, obs: np.ndarray) -> dict:
    """{"<layer>.spikes": (T, B, N)} of the chip backend in hardware timing."""
    spikes = Simulator(graph, graph.attrs["target"], timing="hardware").run(obs, ("spikes",))
    return {f"{name}.spikes": spikes.spikes[name].astype(np.int64)
            for name in graph.neuron_nodes()}


def test_the_exports_host_part_computes_the_simulators_actions(shipped, tmp_path):
    """The export's policy.py, host_ops.py and host.json, given the spikes Lava computes (the
    simulator's hardware timing: equal bit for bit, the tests above), produce the simulator's
    actions bit for bit, and its biases equal the export's inputs.npz."""
    graph = serialize.load(shipped["loihi1"])
    with np.load(IN_FLIGHT) as data:
        obs = data["snn_c10/obs"][::16]
    export(graph, tmp_path / "lava", obs)
    policy = exported_policy(tmp_path / "lava")
    with np.load(tmp_path / "lava" / "inputs.npz") as written:
        for key, value in policy.inputs(obs).items():
            assert np.array_equal(value, written[key]), key
    from snncompile.backends.loihi import make_controller

    theirs = make_controller(graph, "hardware")(obs)
    assert np.array_equal(policy.actions(simulator_trace(graph, obs)), theirs)
    assert np.abs(theirs).max() > 0


@needs_lava
def test_a_policy_trained_for_loihi1_compiles_without_approximation_and_runs_in_lava(tmp_path):
    """The loihi1 fine-tune (train --target loihi1: reset to zero, integer decay, snapped
    weights) compiles with no --allow-approx, runs bit for bit in Lava's fixed-point models
    on 32 in-flight observations, and the export alone (policy.py: its host part, Lava, its
    head) computes the simulator's actions."""
    graph_path, obs_path = tmp_path / "loihi1.snn", tmp_path / "obs.npy"
    assert main(["compile", str(TARGET_TRAINED), "--target", "loihi1", "-o",
                 str(graph_path)]) == 0
    with np.load(IN_FLIGHT) as data:
        np.save(obs_path, data["snn_c10/obs"][4::8])
    out = tmp_path / "lava"
    assert main(["lava", str(graph_path), "-o", str(out), "--obs", str(obs_path),
                 "--episodes", "0"]) == 0
    graph = serialize.load(graph_path)
    assert graph.attrs["source"]["trained_for"] == "loihi1"
    actions, trace_path = tmp_path / "actions.npy", tmp_path / "trace.npz"
    done = subprocess.run([str(LAVA_PYTHON), str(out / "policy.py"), "--obs", str(obs_path),
                           "--out", str(actions), "--trace", str(trace_path)],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    with np.load(trace_path) as trace:
        compared = assert_bit_exact(graph, np.load(obs_path), dict(trace), "loihi1-trained")
    assert compared == 12 * 192 * 32
    from snncompile.backends.loihi import make_controller

    assert np.array_equal(np.load(actions), make_controller(graph, "hardware")(np.load(obs_path)))


@needs_lava
def test_a_current_based_layer_and_a_delayed_recurrence_run_bit_exact_in_lava(shipped,
                                                                               tmp_path):
    graph = _cuba_with_delayed_recurrence(serialize.load(shipped["loihi1"]))
    network = lava_network(graph)
    assert [c.delay for c in network.connections] == [1, 2, 1]  # fc2, rec2 (DelayDense), fc3
    with np.load(IN_FLIGHT) as data:
        obs = data["snn_c10/obs"][3::16]
    export(graph, tmp_path / "lava", obs)
    trace = run_in_lava(tmp_path / "lava")
    compared = assert_bit_exact(graph, obs, trace, "IntCubaLIF + DelayDense")
    assert trace["lif2.spikes"].sum() > 0 and np.abs(trace["lif2.u"]).max() > 0
    print(f"\nIntCubaLIF + recurrence over 2 timesteps: {compared:,} neuron-timesteps bit-exact")


@needs_lava
@pytest.mark.parametrize("target,count", [("loihi1", 5), ("loihi2", 20)])
def test_the_nir_papers_braille_network_runs_its_streams_bit_exact_in_lava(target, count,
                                                                           tmp_path):
    """The reset-to-zero Braille graph (recurrent CubaLIF, biased recurrent and output
    synapses; tests/nir_paper) on seeded 256-step spike streams (20 for loihi2, 5 for loihi1:
    the same export path at its other encodings): its input current and its synapse biases
    into u enter Lava as a_in from a RingBuffer, every state carried."""
    from tests.test_nir_paper import _braille, _braille_streams

    streams = _braille_streams(count)
    graph = api.compile_graph(_braille("braille_noDelay_bias_zero"), target, streams)[0]
    network = export(graph, tmp_path / "lava", streams)
    assert network.stream and [x.host_mode for x in network.layers] == ["a_in", None]
    assert all(x.a_in_terms for x in network.layers)  # the recurrent and the output biases
    trace = run_in_lava(tmp_path / "lava")
    compared = assert_bit_exact(graph, streams, trace, f"Braille {target}")
    assert int(trace["timesteps"]) == 256 and trace["lif2.spikes"].sum() > 0
    print(f"\nBraille {target}: {compared:,} neuron-timesteps bit-exact in Lava")


def test_a_stream_export_takes_streams_and_refuses_rows(tmp_path):
    from tests.test_nir_paper import _braille, _braille_streams

    streams = _braille_streams(2)
    graph = api.compile_graph(_braille("braille_noDelay_bias_zero"), "loihi1", streams)[0]
    with pytest.raises(SnnCompileError, match=r"give \(batch, steps, 12\) streams"):
        export(graph, tmp_path / "rows", streams[:, 0])
    assert not (tmp_path / "rows").exists()


# ---- seeded random graphs ----


def _compiled(seed: int):
    graph, target, allow, calibration = random_float_case(seed, kinds=LAVA_KINDS, shapes=False)
    if target not in ("loihi1", "loihi2"):
        return None
    profile = get_profile(target)
    try:
        with np.errstate(all="ignore"):
            return place(quantize(graph, profile, calibration, allow)[0], profile), calibration
    except (QuantizationError, PlacementError):
        return None


@functools.cache
def random_cases() -> tuple[dict, dict]:
    """({seed: (graph, calibration)} Lava can run, {seed: refusal}) of the Loihi seeds."""
    exportable, refused = {}, {}
    for seed in RANDOM_SEEDS:
        case = _compiled(seed)
        if case is None:
            continue
        try:
            lava_network(case[0])
            exportable[seed] = case
        except LavaExportError as err:
            refused[seed] = str(err)
    return exportable, refused


def test_random_graphs_lava_cannot_run_are_refused_in_one_line_naming_the_node():
    exportable, refused = random_cases()
    assert len(exportable) >= 5, sorted(exportable)
    for message in refused.values():
        assert message.startswith("cannot export to Lava: node '") and "\n" not in message


def _observations(calibration: np.ndarray, seed: int, network) -> np.ndarray:
    """As many as the recording budget allows, spread over calibration, wide and special."""
    obs = extreme_observations(calibration, seed)
    count = max(1, min(16, ITEMS_PER_GRAPH // (3 * network.neurons * network.timesteps)))
    return obs[np.linspace(0, len(obs) - 1, count).round().astype(int)]


@needs_lava
def test_seeded_random_graphs_run_bit_exact_in_lava(tmp_path):
    exportable, _ = random_cases()
    compared = {}
    for seed, (graph, calibration) in exportable.items():
        obs = _observations(calibration, seed, lava_network(graph))
        export(graph, tmp_path / f"seed{seed}", obs)
        trace = run_in_lava(tmp_path / f"seed{seed}")
        compared[seed] = assert_bit_exact(graph, obs, trace, f"seed {seed}")
    print(f"\nrandom graphs (seed: neuron-timesteps): {compared}; "
          f"{sum(compared.values()):,} bit-exact in Lava")


# ---- refusals and bad input, one line each, exit 2, nothing written ----


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "snncompile.cli", *args],
                          capture_output=True, text=True, cwd=ROOT)


def _one_line_error(done: subprocess.CompletedProcess) -> str:
    assert done.returncode == 2 and done.stdout == "", (done.returncode, done.stdout)
    assert done.stderr.startswith("snncompile: error: ") and done.stderr.count("\n") == 1
    return done.stderr


def test_the_loihi2_graph_with_subtract_reset_is_refused_by_the_cli(shipped, tmp_path):
    err = _one_line_error(_cli("lava", str(shipped["loihi2"]), "-o", str(tmp_path / "lava")))
    assert "node 'lif1'" in err and "reset 'subtract'" in err and "resets v to 0" in err
    assert list(tmp_path.iterdir()) == []


def test_bad_inputs_are_one_line_errors_and_write_nothing(tmp_path):
    float_graph = serialize.save(small_snn(), tmp_path / "float.snn")
    (tmp_path / "notes.txt").write_text("not a graph")
    (tmp_path / "fake.snn").write_text("not a zip")
    (tmp_path / "taken").write_text("a file")
    before = sorted(tmp_path.iterdir())
    out = str(tmp_path / "lava")
    assert "a float op" in _one_line_error(_cli("lava", str(float_graph), "-o", out))
    assert "neither an snncompile graph" in _one_line_error(
        _cli("lava", str(tmp_path / "notes.txt"), "-o", out))
    assert "corrupt graph file" in _one_line_error(_cli("lava", str(tmp_path / "fake.snn"),
                                                        "-o", out))
    assert "is a file" in _one_line_error(_cli("lava", str(float_graph), "-o",
                                               str(tmp_path / "taken")))
    assert sorted(tmp_path.iterdir()) == before and (tmp_path / "taken").read_text() == "a file"


def _tiny_loihi1_graph() -> Graph:
    profile = get_profile("loihi1")
    calibration = np.random.default_rng(0).normal(0, 1, (64, 6))
    graph = quantize(small_snn(reset="zero"), profile, calibration)[0]
    return place(graph, profile)


def _weight_200(op):
    weight = op.weight.astype(np.int16)
    weight[0, 0] = 200
    return ops.IntDense(weight, op.bias, op.shift, op.current_bits)


MISMATCHES = [  # (node, its op changed to, what the refusal says)
    ("lif2", lambda op: ops.IntLIF(op.threshold, op.decay, "zero", 16), "v_bits 16"),
    ("lif2", lambda op: ops.IntLIF(op.threshold + 64 * np.arange(op.size), op.decay, "zero", 24),
     "thresholds differ"),
    ("lif2", lambda op: ops.IntLIF(op.threshold + 1, op.decay, "zero", 24), "vth << 6"),
    ("lif2", lambda op: ops.IntLIF(op.threshold, 4096, "zero", 24), "dv is 12 bits"),
    ("lif2", lambda op: ops.IntCubaLIF(op.threshold, 0, op.decay, "zero", 24, 24),
     "decay_current 0"),
    ("lif1", lambda op: ops.IntCubaLIF(op.threshold, 100, op.decay, "zero", 24, 24),
     "injected current enters u"),
    ("lif2", lambda op: ops.IntCubaLIF(op.threshold, 100, op.decay, "zero", 24, 24),
     "synapses have biases"),
    ("fc2", _weight_200, "weights outside Lava's 8 bits"),
    ("fc2", lambda op: ops.IntDense(op.weight, op.bias, 5, op.current_bits), "shift 5"),
    ("fc2", lambda op: ops.IntDense(op.weight, op.bias, 14, 32), "16-bit Dense output"),
    ("fc2", lambda op: ops.IntDense(op.weight, op.bias, op.shift, 12), "can wrap at 12 bits"),
]


@pytest.mark.parametrize("node, change, reason", MISMATCHES)
def test_what_lava_computes_differently_is_refused_naming_the_node(node, change, reason):
    graph = _tiny_loihi1_graph()
    lava_network(graph)  # as compiled, it exports
    changed = graph.map_ops(lambda name, op: change(op) if name == node else op)
    with pytest.raises(LavaExportError) as refusal:
        lava_network(changed)
    message = str(refusal.value)
    assert message.startswith(f"cannot export to Lava: node {node!r}") and "\n" not in message
    assert reason in message


def test_a_leaky_integrator_is_refused_naming_the_node():
    """The chip model runs an IntLI on the host; Lava's LIF processes have no such process."""
    graph = _tiny_loihi1_graph()
    integrator = Graph(graph.attrs)
    for name in graph.nodes():
        integrator.add(name, graph.op(name), [(e.source, e.delay)
                                              for e in graph.input_edges(name)])
    integrator.add("li", ops.IntLI(graph.op("lif2").size, 819, 24), "fc2")
    with pytest.raises(LavaExportError, match="node 'li' .*a leaky integrator"):
        lava_network(integrator)


def test_graphs_for_other_targets_are_refused():
    graph = _tiny_loihi1_graph()
    mcu = graph.map_ops(lambda name, op: op, {**graph.attrs, "target": "cortex-m7"})
    with pytest.raises(LavaExportError, match="compiled for cortex-m7; compile it with"):
        lava_network(mcu)


def test_an_export_replaces_an_earlier_one_but_no_other_folder(tmp_path, capsys):
    graph = serialize.save(_tiny_loihi1_graph(), tmp_path / "g.snn")
    out = tmp_path / "lava"
    assert main(["lava", str(graph), "-o", str(out)]) == 0
    assert "run it in Lava" in capsys.readouterr().out
    network = json.loads((out / "network.json").read_text())
    assert network["batch"] == 1 and network["timesteps"] == 5 + 2 - 1
    assert main(["lava", str(graph), "-o", str(out)]) == 0  # an earlier export is replaced
    other = tmp_path / "mine"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    assert main(["lava", str(graph), "-o", str(other)]) == 2
    assert "not a Lava export" in capsys.readouterr().err
    assert [p.name for p in other.iterdir()] == ["keep.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.snn", "lava", "mine"]


def test_wrong_observations_are_one_line_errors(tmp_path, capsys):
    graph = serialize.save(_tiny_loihi1_graph(), tmp_path / "g.snn")
    np.save(tmp_path / "wide.npy", np.zeros((3, 7)))
    assert main(["lava", str(graph), "-o", str(tmp_path / "a"), "--obs",
                 str(tmp_path / "wide.npy")]) == 2
    assert "--obs: give (batch, 6) observations, got shape (3, 7)" in capsys.readouterr().err
    assert main(["lava", str(graph), "-o", str(tmp_path / "a"), "--obs",
                 str(tmp_path / "missing.npy")]) == 2
    assert "--obs" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.snn", "wide.npy"]


def test_a_failure_while_writing_leaves_no_folder_behind(tmp_path, monkeypatch):
    def fail_half_way(staging, *args):
        (staging / "arrays").mkdir()
        raise OSError("disk full")

    monkeypatch.setattr(folder, "_fill", fail_half_way)
    with pytest.raises(OSError, match="disk full"):
        export(_tiny_loihi1_graph(), tmp_path / "lava")
    assert list(tmp_path.iterdir()) == []


def test_lava_prints_the_exports_flight_against_the_float_policy(shipped, tmp_path, capsys):
    """The export's flight is the chip backend's in hardware timing (what Lava computes) on
    the same seeds as the float policy's; a graph that flies no task says so."""
    from snncompile.api import exported_flight

    assert main(["lava", str(shipped["loihi1"]), "-o", str(tmp_path / "a"), "--episodes", "2",
                 "--float", str(SHIPPED)]) == 0
    out = capsys.readouterr().out
    assert "flight (2 episodes, seed 0): the export (hardware timing)" in out
    assert f"float policy ({SHIPPED})" in out  # the graph's own source: no remark
    assert main(["lava", str(shipped["loihi1"]), "-o", str(tmp_path / "d"), "--episodes", "1",
                 "--float", str(ROOT / "examples" / "policies" / "ann.zip")]) == 0
    assert "not the policy the graph was compiled from" in capsys.readouterr().out
    flights = exported_flight(shipped["loihi1"], 2, float_policy=SHIPPED)
    assert flights["exported"]["mean_reward"] != flights["float"]["mean_reward"]
    assert exported_flight(shipped["loihi1"], 1)["float"] is None  # no source beside it
    graph = serialize.save(_tiny_loihi1_graph(), tmp_path / "g.snn")
    assert main(["lava", str(graph), "-o", str(tmp_path / "b")]) == 0
    assert "(no flight)" in capsys.readouterr().err
    assert main(["lava", str(shipped["loihi1"]), "-o", str(tmp_path / "c"), "--episodes", "1",
                 "--float", str(shipped["loihi2"])]) == 2
    assert "an integer graph; give the float policy" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()  # refused before writing
