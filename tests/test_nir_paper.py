"""The NIR paper's networks (tests/nir_paper, from github neuromorphs/NIR paper/) against
the paper's published traces: outside oracles, not this project's numbers."""

import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("nir", reason="needs the nir package")

from snncompile import api, backends  # noqa: E402
from snncompile.errors import SnnCompileError  # noqa: E402
from snncompile.ir.nir_io import NirAssumptionWarning, import_nir  # noqa: E402

PAPER = Path(__file__).parent / "nir_paper"
INTEGER_TARGETS = ("loihi1", "loihi2", "cortex-m7", "spinnaker2")


def _trace(name: str) -> np.ndarray:
    """A platform's csv: columns input, v, spike, one row per timestep."""
    return np.loadtxt(PAPER / f"lif_{name}.csv", delimiter=",")


def _lif(**options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NirAssumptionWarning)
        return import_nir(PAPER / "lif_norse.nir", **options)


def _spike_steps(outputs: np.ndarray) -> list:
    return np.nonzero(outputs[0, :, 0])[0].tolist()


def test_lif_norse_spikes_when_the_exact_solution_does_and_follows_norses_membrane():
    exact, norse = _trace("exact"), _trace("norse")
    stream = exact[None, :, :1]
    result = backends.run("numpy", _lif(), stream, record=("spikes", "membranes"))
    assert _spike_steps(result.outputs) == np.nonzero(exact[:, 2])[0].tolist() \
        == [460, 510, 710, 760]
    # Norse's trace is the same forward Euler, written in float32
    np.testing.assert_allclose(result.membranes["1"][:, 0, 0], norse[:, 1], rtol=0, atol=1e-6)


def test_the_exact_discretization_also_spikes_with_the_exact_solution():
    stream = _trace("exact")[None, :, :1]
    outputs = backends.run("numpy", _lif(discretization="exact"), stream).outputs
    assert _spike_steps(outputs) == [460, 510, 710, 760]


def test_lif_norse_on_every_integer_target_spikes_within_a_timestep_of_numpy():
    stream = _trace("exact")[None, :, :1]
    graph = _lif()
    float_steps = np.array(_spike_steps(backends.run("numpy", graph, stream).outputs))
    found = {}
    for target in INTEGER_TARGETS:
        int_graph, _ = api.compile_graph(graph, target, stream)
        reference = backends.run("numpy-int", int_graph, stream).outputs
        steps = np.array(_spike_steps(reference))
        assert len(steps) == len(float_steps) and np.all(np.abs(steps - float_steps) <= 1), target
        found[target] = steps.tolist()
        # every integer backend of the target equals numpy-int bit for bit
        assert np.array_equal(backends.run("c", int_graph, stream).outputs, reference), target
        if target != "cortex-m7":
            from snncompile.backends.loihi.sim import Simulator

            sim = Simulator(int_graph, target)
            for engine in ("kernel", "model"):
                assert np.array_equal(sim.run(stream, (), engine=engine).outputs, reference)
    assert len({tuple(v) for v in found.values()}) == 1  # the integer targets agree


def test_the_norse_convention_needs_the_papers_dt_to_compute_the_papers_neuron():
    """Norse's from_nir defaults to dt = 1e-3: the neuron then leaks 10x faster per step and
    spikes elsewhere, as Norse itself would compute it without dt=1e-4."""
    stream = _trace("exact")[None, :, :1]
    at_paper_dt = backends.run("numpy", _lif(convention="norse", dt=1e-4), stream).outputs
    assert _spike_steps(at_paper_dt) == [460, 510, 710, 760]
    at_norse_default = _lif(convention="norse")
    assert at_norse_default.op("1").beta == pytest.approx(1 - 1e-3 * 400)


def test_an_import_states_its_convention_once():
    with pytest.warns(NirAssumptionWarning) as caught:
        import_nir(PAPER / "lif_norse.nir")
    (warning,) = caught
    text = str(warning.message)
    assert "convention 'nir'" in text and "dt=0.0001 (the NIR paper's time step)" in text
    assert "euler integration" in text and "resets to its v_reset" in text


@pytest.mark.parametrize("options, message", [
    (dict(cycles=5), "runs one timestep per input"),
    (dict(reset="subtract"), "resets each layer by its own rule \\(v_reset\\)"),
    (dict(convention="brian2"), "unknown convention 'brian2'"),
    (dict(convention="sinabs", dt=1e-3), "takes no time step"),
    (dict(convention="spinnaker2", reset="none"), "it takes reset subtract or zero"),
    (dict(discretization="rk4"), "unknown discretization 'rk4'"),
    (dict(dt=-1.0), "dt must be a positive time step"),
    (dict(convention="snntorch", cycles=4, dt=1e-3), "the snntorch convention fixes dt"),
])
def test_options_a_convention_does_not_take_are_refused(options, message):
    with pytest.raises(SnnCompileError, match=message):
        _lif(**options)


def test_braille_cubalif_is_refused_in_nirs_forward_euler_and_imported_as_norse_reads_it():
    """NIR's forward Euler (its reference implementation) feeds the membrane the previous
    step's synaptic current, which snncompile's CubaLIF does not compute: refused, never
    approximated. Norse's from_nir feeds it this step's current: imported, the recurrent
    file's edge order notwithstanding (the feed-forward input comes first)."""
    path = PAPER / "braille_noDelay_bias_zero.nir"
    with pytest.raises(SnnCompileError, match="node 'lif1.lif' \\(CubaLIF\\): in euler "
                                              "integration of NIR's ODEs the membrane reads"):
        import_nir(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NirAssumptionWarning)
        graph = import_nir(path, convention="norse", dt=1e-4)
    # the loop's weights have a bias: their previous output closes it (nirtorch's executor)
    assert [(e.source, e.delay) for e in graph.input_edges("lif1.lif")] == \
        [("fc1", 0), ("lif1.w_rec", 1)]
    assert graph.input_edges("lif1.w_rec")[0].delay == 0
    assert {graph.op(n).reset for n in graph.neuron_nodes()} == {"zero"}
    stream = np.random.default_rng(0).uniform(0, 1, (2, 256, 12)) < 0.1
    outputs = backends.run("numpy", graph, stream.astype(float)).outputs
    assert outputs.shape == (2, 256, 7)


def _braille(name: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NirAssumptionWarning)
        return import_nir(PAPER / f"{name}.nir", convention="norse", dt=1e-4)


def _braille_streams(count: int = 20, seed: int = 0) -> np.ndarray:
    """Seeded spike streams of the Braille input's shape: 12 taxels x 256 timesteps."""
    return (np.random.default_rng(seed).uniform(0, 1, (count, 256, 12)) < 0.1).astype(float)


@pytest.mark.parametrize("target", ["loihi1", "loihi2", "cortex-m7"])
@pytest.mark.parametrize("name", ["braille_noDelay_bias_zero",
                                  "braille_noDelay_noBias_subtract"])
def test_braille_compiles_and_every_integer_backend_agrees_bit_for_bit(name, target):
    """numpy-int (the integer semantics' definition) is the reference: the chip model in both
    engines and the emitted C equal it on every output of every timestep."""
    from snncompile.backends.loihi.sim import Simulator

    streams = _braille_streams()
    graph = _braille(name)
    int_graph, _ = api.compile_graph(graph, target, streams)
    reference = backends.run("numpy-int", int_graph, streams).outputs
    assert reference.shape == (20, 256, 7) and 0.01 < reference.mean() < 0.9
    assert np.array_equal(backends.run("c", int_graph, streams).outputs, reference)
    if target != "cortex-m7":
        sim = Simulator(int_graph, target)
        for engine in ("kernel", "model"):
            assert np.array_equal(sim.run(streams, (), engine=engine).outputs, reference)


def _norse_run(name: str, streams: np.ndarray) -> dict:
    """Norse's own run of the file (norse.torch.from_nir, dt = 1e-4, its default reset to
    v_reset), timestep by timestep: outputs, lif1's spikes and its membrane after reset."""
    import nir
    import norse.torch
    import torch

    module = norse.torch.from_nir(nir.read(PAPER / f"{name}.nir"), dt=1e-4)
    state, outputs, spikes, membranes = None, [], [], []
    with torch.no_grad():
        for t in range(streams.shape[1]):
            out, state = module(torch.as_tensor(streams[:, t], dtype=torch.float32), state)
            outputs.append(out.numpy().copy())
            spikes.append(state.cache["lif1_lif"].numpy().copy())
            membranes.append(state.state["lif1_lif"][0][1].v.numpy().copy())
    return {"outputs": np.stack(outputs, axis=1), "spikes": np.stack(spikes),
            "membranes": np.stack(membranes)}


@pytest.mark.parametrize("name", ["braille_noDelay_bias_zero",
                                  "braille_noDelay_noBias_subtract"])
def test_braille_equals_norses_own_run_of_the_file(name):
    """Oracle: Norse 1.1.0 running the same file (from_nir's defaults: reset to v_reset) on
    the same 20 seeded 256-step streams. Spikes of lif1 and of the output layer equal at every
    timestep; lif1's membrane (after reset, as Norse keeps it) within 1e-5 relative: Norse
    computes in float32, whose resolution at the largest membranes here (~150) is 1.5e-5.
    The "subtract" file was trained with subtraction, but NIR 1.0 has no reset-mode field:
    the file says v_reset = 0, and both Norse and snncompile read it so."""
    pytest.importorskip("norse", reason="needs the norse package (make test installs "
                                        "norse==1.1.0 --no-deps)")
    streams = _braille_streams()
    theirs = _norse_run(name, streams)
    ours = backends.run("numpy", _braille(name), streams, record=("spikes", "membranes"))
    spikes = ours.spikes["lif1.lif"]
    assert spikes.sum() > 500 and ours.outputs.sum() > 500  # both layers fire
    assert np.array_equal(spikes, theirs["spikes"])
    assert np.array_equal(ours.outputs, theirs["outputs"])
    after_reset = ours.membranes["lif1.lif"] * (1 - spikes)
    np.testing.assert_allclose(after_reset, theirs["membranes"], rtol=1e-5, atol=1e-5)


def test_braille_stream_runs_bit_for_bit_on_the_emulated_cortex_m7(tmp_path):
    """The emitted C's self-test on QEMU: one 48-step Braille stream, reset once, then one
    advance per timestep, every output equal to numpy-int's (the self-test compares bits)."""
    from snncompile.backends.c import mcu
    from snncompile.backends.c.emit import emit_c
    from snncompile.backends.c.host import selftest_cases, write_sources

    if mcu.missing_tools():
        pytest.skip(f"the Cortex-M7 check needs {mcu.PACKAGES}")
    streams = _braille_streams(4)
    int_graph, _ = api.compile_graph(_braille("braille_noDelay_bias_zero"), "cortex-m7", streams)
    obs, expected = selftest_cases(int_graph, 48)
    assert expected.shape == (48, 7)
    np.testing.assert_array_equal(expected, backends.run("numpy-int", int_graph,
                                                         obs[None].astype(float)).outputs[0])
    write_sources(emit_c(int_graph, obs, expected), tmp_path)
    result = mcu.report(tmp_path)
    assert result["selftest_mismatches"] == 0 and result["verdict"] == "PASS"
    assert len(result["instructions_each_step"]) == 48 and result["instructions_per_step"] > 0


def test_the_side_by_side_script_reproduces_its_committed_table(tmp_path):
    """examples/nir_paper.py (README's NIR paper tables) on 2 streams: the LIF spike steps
    equal the committed examples/nir_paper.json's, every integer backend is bit-exact."""
    import json

    from tests.test_readme_commands import EXAMPLES, run_example

    out = tmp_path / "nir_paper.json"
    run_example(str(EXAMPLES / "nir_paper.py"), "--streams", "2", "--out", str(out))
    fresh = json.loads(out.read_text())
    committed = json.loads((EXAMPLES / "nir_paper.json").read_text())
    assert fresh["lif"] == committed["lif"]
    assert all(steps == [460, 510, 710, 760] for steps in fresh["lif"]["snncompile"].values())
    for row in fresh["braille"].values():
        assert all(all(t["bit_exact"].values()) for t in row["targets"].values())


@pytest.mark.parametrize("options, message", [
    (dict(convention="norse"), r"node 'lif1.lif' dt 0.001 s exceeds tau_syn 0.000222222 s: "
                               r"forward Euler needs dt <= tau"),
    (dict(convention="norse", dt=1e-4, discretization="exact"),
     "Norse's from_nir integrates with forward Euler"),
    (dict(dt=1e-300, convention="norse"), "is negligible against tau_syn"),
])
def test_a_time_step_the_file_cannot_be_integrated_with_is_named(options, message):
    """Norse's own default dt (1e-3) exceeds the Braille synapse's tau_syn (2.2e-4): forward
    Euler would give a leak 1 - dt/tau of -3.5."""
    with pytest.raises(SnnCompileError, match=message):
        import_nir(PAPER / "braille_noDelay_bias_zero.nir", **options)


def test_norse_resets_to_zero_whatever_the_files_v_reset_says(tmp_path):
    """Norse's from_nir passes no v_reset to its cells (norse/torch/utils/import_nir.py), so a
    file's non-zero v_reset is read as 0 under --convention norse, and said; the nir
    convention, which resets to v_reset as NIR states, refuses it."""
    import nir

    lif = nir.read(PAPER / "lif_norse.nir")
    lif.nodes["1"].v_reset = np.array([0.05], dtype=np.float32)
    path = tmp_path / "reset.nir"
    nir.write(path, lif)
    with pytest.warns(NirAssumptionWarning, match="v_reset 0.05 ignored \\(norse resets by its "
                                                  "own rule, zero\\)"):
        graph = import_nir(path, convention="norse", dt=1e-4)
    assert graph.op("1").reset == "zero"
    with pytest.raises(SnnCompileError, match="v_reset 0.05: a non-zero reset potential"):
        import_nir(path)
