"""The C backend: golden emitted files, the runtime against fixedpoint.py (hypothesis), the host
library against the reference (shipped policies, random graphs, 10,000 in-flight observations),
a sanitizer build, the CLI, and the self-test on an emulated Cortex-M7 (QEMU)."""

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from snncompile import backends
from snncompile.backends import numpy_ref
from snncompile.backends.c import mcu
from snncompile.backends.c.emit import emit_c
from snncompile.backends.c.host import HostPolicy, selftest_cases, write_sources
from snncompile.cli import main
from snncompile.errors import SnnCompileError
from snncompile.ir import fixedpoint as fx
from snncompile.ir import ops, serialize
from snncompile.ir.graph import Graph
from snncompile.lower.builders import policy_attrs
from tests.c_shim import runtime_shim
from tests.conformance.cases import INT_CASES

GOLDEN = Path(__file__).parent / "golden"
pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="the C backend needs a C compiler (package gcc)")


def _emitted(case_name: str) -> dict:
    case = next(c for c in INT_CASES if c.name == case_name)
    graph = case.build()
    obs = np.array([case.obs], np.float32)
    return emit_c(graph, obs, numpy_ref.run(graph, obs.astype(np.float64)).outputs)


@pytest.mark.parametrize("case", ["int_recurrent_lif", "int_cuba_lif", "int32_lif_subtract"])
def test_emitted_files_are_byte_stable_goldens(case):
    files = _emitted(case)
    assert files == _emitted(case)
    for name, text in files.items():
        golden = GOLDEN / "c" / f"{case}.{name}"
        assert golden.read_text() == text, f"{golden} differs: rerun emit on purpose only"


@pytest.fixture(scope="module")
def runtime():
    return runtime_shim(("wrap", "saturate", "shift", "round", "saturating_round", "inject",
                         "inject_pow2f", "dense_out", "decay32"))


I40 = st.integers(-(1 << 40), 1 << 40)
INT32_RANGE = st.integers(-(1 << 31), (1 << 31) - 1)


@settings(max_examples=300, deadline=None)
@given(x=st.integers(-(1 << 62), (1 << 62) - 1), bits=st.integers(1, 40))
def test_runtime_wrap_and_saturate_match_fixedpoint(runtime, x, bits):
    assert runtime.shim_wrap(ctypes.c_int64(x), bits) == int(fx.wrap(np.int64(x), bits))
    assert runtime.shim_saturate(ctypes.c_int64(x), bits) == int(fx.saturate(np.int64(x), bits))


@settings(max_examples=300, deadline=None)
@given(x=I40, k=st.integers(-31, 20))
def test_runtime_shift_matches_fixedpoint(runtime, x, k):
    assert runtime.shim_shift(ctypes.c_int64(x), k) == int(fx.shift(np.int64(x), k))


@settings(max_examples=300, deadline=None)
@given(acc=st.integers(-(1 << 31), (1 << 31) - 1), k=st.integers(-8, 31),
       bias=st.one_of(INT32_RANGE, st.integers(-(1 << 40), 1 << 40)), bits=st.integers(8, 40))
def test_runtime_dense_out_matches_int_dense(runtime, acc, k, bias, bits):
    """snn_dense_out (its 32-bit fast path included) = fixedpoint.int_dense on one row."""
    expected, _ = fx.int_dense(np.array([[acc]]), np.ones((1, 1), np.int64), np.array([bias]),
                               k, bits)
    assert runtime.shim_dense_out(ctypes.c_int64(acc), k, ctypes.c_int64(bias), bits) == \
        int(expected[0, 0])


@settings(max_examples=300, deadline=None)
@given(v=st.integers(-(1 << 31), (1 << 31) - 1), d=st.integers(0, 4096))
def test_runtime_32_bit_decay_matches_fixedpoint_on_the_whole_range(runtime, v, d):
    assert runtime.shim_decay32(ctypes.c_int32(v), ctypes.c_int32(d)) == int(fx.decay(v, d))


ANY_FLOAT32 = st.one_of(st.floats(-1e4, 1e4, width=32), st.floats(width=32),
                       st.sampled_from([np.inf, -np.inf, np.nan, 3.4e38, -3.4e38, 1e13]))


@settings(max_examples=400, deadline=None)
@given(x=ANY_FLOAT32, scale=st.floats(1e-3, 1e5), bits=st.integers(8, 32), loihi=st.booleans())
def test_runtime_injection_matches_fixedpoint(runtime, x, scale, bits, loihi):
    """Every float32 input, NaN, +-inf and values far beyond the range included, has one
    defined result, the same in C and in fixedpoint.inject (no undefined conversion)."""
    mant, exp = (13, 3) if loihi else (0, 0)
    ours = runtime.shim_inject(ctypes.c_float(x), ctypes.c_double(scale), bits, mant, exp)
    ref, _ = fx.inject(np.array([x], np.float32), np.array([scale]), bits, mant, exp)
    assert ours == int(ref[0])


@settings(max_examples=400, deadline=None)
@given(x=ANY_FLOAT32, k=st.integers(-40, 40), bits=st.integers(8, 32))
def test_single_precision_injection_equals_the_double_one(runtime, x, k, bits):
    """snn_inject_pow2f (no double: for an FPU with single precision only) = fixedpoint.inject
    for every power-of-two scale."""
    ours = runtime.shim_inject_pow2f(ctypes.c_float(x), ctypes.c_float(2.0 ** k), bits)
    ref, _ = fx.inject(np.array([x], np.float32), np.array([2.0 ** k]), bits, 0, 0)
    assert ours == int(ref[0])


def test_injection_saturates_by_hand():
    """Hand-computed: limit 2^7 - 1 = 127 for 8 bits; NaN -> 0; rounding half away from 0."""
    x = np.array([np.nan, np.inf, -np.inf, 1e13, -1e13, 2.5, -2.5, 126.5, 200.0])
    q, saturated = fx.inject(x, np.ones(9), 8, 0, 0)
    assert q.tolist() == [0, 127, -127, 127, -127, 3, -3, 127, 127]
    assert saturated == 6  # NaN, +-inf, +-1e13, 200 (126.5 rounds to 127, inside the range)
    assert fx.inject(np.array([1e13 * 2 ** 22]), np.ones(1), 32, 0, 0)[0].tolist() == \
        [(1 << 31) - 1]


INT32 = st.integers(-(1 << 31), (1 << 31) - 1)
EDGES32 = st.sampled_from([-(1 << 31), -(1 << 31) + 1, -1, 0, 1, (1 << 31) - 1])


@settings(max_examples=300, deadline=None)
@given(currents=st.lists(st.one_of(INT32, EDGES32), min_size=1, max_size=24),
       d=st.one_of(st.integers(0, 4096), st.sampled_from([0, 2047, 2048, 2049, 4096])),
       thr=st.one_of(st.integers(0, (1 << 31) - 1), st.sampled_from([0, (1 << 31) - 1])),
       reset=st.integers(0, 1))
def test_runtime_32_bit_lif_kernel_matches_fixedpoint(runtime, currents, d, thr, reset):
    """snn_lif32 keeps the pending part of the next update instead of v: from rest it must give
    fixedpoint.lif_step's membranes and spikes, saturation included."""
    steps = len(currents)
    v_c, s_c = (ctypes.c_int64 * steps)(), (ctypes.c_int * steps)()
    runtime.shim_lif32_run((ctypes.c_int32 * steps)(*currents), steps, d, thr, reset, v_c, s_c)
    v, s = np.zeros(1, np.int64), np.zeros(1, np.int64)
    for t, current in enumerate(currents):
        v, s, _ = fx.lif_step(v, s, np.array([current]), d, np.array([thr]),
                              ("subtract", "zero")[reset], 32)
        assert (v_c[t], s_c[t]) == (int(v[0]), int(s[0])), f"cycle {t}"


CURRENTS = st.lists(st.one_of(st.integers(-(1 << 33), 1 << 33), EDGES32), min_size=1,
                    max_size=24)


@settings(max_examples=300, deadline=None)
@given(currents=CURRENTS, d=st.integers(0, 4096), thr=st.integers(1, (1 << 31) - 1),
       reset=st.integers(0, 1), v_bits=st.integers(8, 32))
def test_runtime_generic_lif_matches_fixedpoint(runtime, currents, d, thr, reset, v_bits):
    """snn_lif_step32 (the emitted code's neuron path for layers off the 32-bit kernel) from
    rest: fixedpoint.lif_step's membranes and spikes, cycle by cycle."""
    steps, thr = len(currents), min(thr, (1 << (v_bits - 1)) - 1)
    v_c, s_c = (ctypes.c_int64 * steps)(), (ctypes.c_int * steps)()
    runtime.shim_lif_step32_run((ctypes.c_int64 * steps)(*currents), steps, d, thr, reset,
                                v_bits, v_c, s_c)
    v, s = np.zeros(1, np.int64), np.zeros(1, np.int64)
    for t, current in enumerate(currents):
        v, s, _ = fx.lif_step(v, s, np.array([current]), d, np.array([thr]),
                              ("subtract", "zero")[reset], v_bits)
        assert (v_c[t], s_c[t]) == (int(v[0]), int(s[0])), f"cycle {t}"


@settings(max_examples=300, deadline=None)
@given(currents=CURRENTS, du=st.integers(0, 4096), dv=st.integers(0, 4096),
       thr=st.integers(1, (1 << 31) - 1), reset=st.integers(0, 1), bits=st.integers(8, 32),
       v_bits=st.integers(8, 32))
def test_runtime_cuba_lif_matches_fixedpoint(runtime, currents, du, dv, thr, reset, bits,
                                             v_bits):
    """snn_cuba_lif_step32 from rest: fixedpoint.cuba_lif_step's currents (wrapping),
    membranes (saturating) and spikes, cycle by cycle."""
    steps, thr = len(currents), min(thr, (1 << (v_bits - 1)) - 1)
    u_c, v_c, s_c = (ctypes.c_int64 * steps)(), (ctypes.c_int64 * steps)(), \
        (ctypes.c_int * steps)()
    runtime.shim_cuba_lif_step32_run((ctypes.c_int64 * steps)(*currents), steps, du, dv, thr,
                                     reset, bits, v_bits, u_c, v_c, s_c)
    u, v, s = (np.zeros(1, np.int64) for _ in range(3))
    for t, current in enumerate(currents):
        u, v, s, _, _ = fx.cuba_lif_step(u, v, s, np.array([current]), du, dv, np.array([thr]),
                                         ("subtract", "zero")[reset], bits, v_bits)
        assert (u_c[t], v_c[t], s_c[t]) == (int(u[0]), int(v[0]), int(s[0])), f"cycle {t}"


@settings(max_examples=100, deadline=None)
@given(data=st.data(), n8=st.integers(1, 3), n_in=st.integers(1, 6))
def test_runtime_spike_current_wraps_like_int_dense(runtime, data, n8, n_in):
    width = 8 * n8
    rows = np.array(data.draw(st.lists(st.one_of(INT32, EDGES32), min_size=n_in * width,
                                       max_size=n_in * width)), np.int32).reshape(n_in, width)
    bias = np.array(data.draw(st.lists(INT32, min_size=width, max_size=width)), np.int32)
    spikes = np.array(data.draw(st.lists(st.integers(0, n_in - 1), max_size=n_in)), np.int16)
    out = np.zeros(width, np.int32)
    runtime.shim_spike_current32(out.ctypes.data_as(ctypes.c_void_p),
                                 bias.ctypes.data_as(ctypes.c_void_p),
                                 rows.ctypes.data_as(ctypes.c_void_p), n8,
                                 spikes.ctypes.data_as(ctypes.c_void_p), len(spikes))
    total = bias.astype(np.int64) + rows[spikes].astype(np.int64).sum(axis=0)
    assert out.tolist() == fx.wrap(total, 32).tolist()


@pytest.mark.parametrize("target", ["cortex-m7", "loihi2", "loihi1"])
def test_host_library_is_bit_exact_on_the_shipped_policy(target):
    graph = serialize.load(GOLDEN / f"snn_c10_{target}.v1.snn")
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs, expected = data["snn_c10/obs"], data[f"snn_c10/{target}"]
    assert HostPolicy(graph).step_batch(obs).tobytes() == expected.tobytes()


def test_host_library_on_10000_in_flight_observations():
    from snncompile.flight.evaluate import fly_episodes

    graph = serialize.load(GOLDEN / "snn_c10_cortex-m7.v1.snn")
    _, obs = fly_episodes(numpy_ref.make_int_controller(graph), 20, seed=3, record_obs=10_000)
    assert obs.shape[0] == 10_000
    ours = HostPolicy(graph).step_batch(obs)
    assert ours.tobytes() == numpy_ref.run(graph, obs, record=()).outputs.tobytes()


@pytest.mark.parametrize("seed", range(4))
def test_host_library_matches_the_reference_on_random_graphs(seed):
    from snncompile.integer.quantize import quantize
    from snncompile.integer.targets import CORTEX_M7, LOIHI2
    from tests.graphs import random_snn

    float_graph = random_snn(seed, cuba=seed % 2 == 1, recurrent=seed < 2)
    obs = np.random.default_rng(seed).normal(0, 1.5, (300, 5)).astype(np.float32)
    graph = quantize(float_graph, (LOIHI2, CORTEX_M7)[seed % 2], obs)[0]
    ref = numpy_ref.run(graph, obs.astype(np.float64), record=()).outputs
    assert HostPolicy(graph).step_batch(obs).tobytes() == ref.tobytes()


def test_an_op_the_emitter_lacks_is_named():
    from dataclasses import dataclass

    from snncompile.ir import ops
    from snncompile.ir.graph import Graph

    @dataclass(frozen=True, eq=False)
    class Tanh(ops._Sized):
        """y = tanh(x): an op the emitter does not know."""

        size: int
        traits = ops.Traits(timing="inherit")

    graph = Graph({"cycles": 1})
    graph.add("x", ops.Input(2))
    graph.add("t", Tanh(2), "x")
    graph.add("y", ops.Output(2), "t")
    with pytest.raises(SnnCompileError, match=r"t = Tanh\(n=2\) <- x: the C emitter has no Tanh"):
        emit_c(graph, np.zeros((0, 2)), np.zeros((0, 2)))


def test_sanitized_self_test_of_the_shipped_policy(tmp_path):
    graph = serialize.load(GOLDEN / "snn_c10_cortex-m7.v1.snn")
    obs, expected = selftest_cases(graph, 8)
    write_sources(emit_c(graph, obs, expected), tmp_path)
    (tmp_path / "main.c").write_text('#include "snn_policy.h"\n'
                                     "int main(void) { return snn_policy_selftest(); }\n")
    cc = shutil.which("cc") or shutil.which("gcc")
    build = subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Wextra", "-pedantic", "-Werror",
                            "-ffp-contract=off", "-fsanitize=undefined,address",
                            "-fno-sanitize-recover=all", f"-I{tmp_path}", str(tmp_path / "main.c"),
                            str(tmp_path / "snn_policy.c"), "-lm", "-o", str(tmp_path / "st")],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(tmp_path / "st")], capture_output=True, text=True)
    assert run.returncode == 0 and run.stderr == ""


def test_emit_c_command_writes_the_sources(tmp_path, capsys):
    out = tmp_path / "emitted"
    assert main(["emit-c", str(GOLDEN / "snn_c10_cortex-m7.v1.snn"), "-o", str(out),
                 "--selftest", "4"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["snn_fixedpoint.h", "snn_policy.c",
                                                     "snn_policy.h"]
    assert "wrote " in capsys.readouterr().out


@pytest.mark.skipif(bool(mcu.missing_tools()),
                    reason=f"the Cortex-M7 check needs {mcu.PACKAGES}")
def _shipped_with_extremes(count: int):
    """The shipped SNN C = 10 (cortex-m7), in-flight observations and the same with one entry
    at 1e13, +-inf or NaN, with numpy-int's actions (issue 18: QEMU and numpy-int disagreed
    on an entry of 1e13)."""
    graph = serialize.load(GOLDEN / "snn_c10_cortex-m7.v1.snn")
    obs, _ = selftest_cases(graph, count)
    extreme = np.repeat(obs[:1], 4, axis=0)
    extreme[np.arange(4), [0, 3, 7, 11]] = [1e13, np.inf, -np.inf, np.nan]
    obs = np.concatenate([obs, extreme]).astype(np.float32)
    return graph, obs, numpy_ref.run(graph, obs.astype(np.float64)).outputs


@pytest.mark.skipif(bool(mcu.missing_tools()),
                    reason=f"the Cortex-M7 check needs {mcu.PACKAGES}")
@pytest.mark.parametrize("fpu", mcu.FPUS)
def test_self_test_passes_on_the_emulated_cortex_m7(tmp_path, fpu):
    """Both FPUs (fpv5-sp-d16: single precision only, no double in the injection) bit-exact
    with numpy-int, extreme observations included; mean, min, max and the worst case."""
    graph, obs, expected = _shipped_with_extremes(6)
    write_sources(emit_c(graph, obs, expected), tmp_path)
    result = mcu.report(tmp_path, fpu=fpu)
    assert result["selftest_mismatches"] == 0 and result["verdict"] == "PASS"
    assert abs(result["instructions_per_tick"] - 40) < 0.01  # QEMU -icount shift=0, 25 MHz
    assert 0 < result["flash_bytes"] < mcu.FLASH_BYTES and 0 < result["ram_bytes"] < mcu.RAM_BYTES
    steps = result["instructions_each_step"]
    assert result["instructions_min"] == pytest.approx(min(steps), abs=1)
    assert result["instructions_max"] == pytest.approx(max(steps), abs=1)
    # every neuron spiking: C = 10 cycles of 2 x 64 spikes, each adding a 64-entry row (81,920
    # synaptic ops, at least one instruction each); no measured step costs more
    assert result["instructions_worst_case"] >= max(81_920, result["instructions_max"])
    assert result["guaranteed_control_hz"] == pytest.approx(
        mcu.CLOCK_HZ / (mcu.CPI * result["instructions_worst_case"]))
    assert result["guaranteed_control_hz"] < result["max_control_hz"]


def test_memory_beyond_the_stm32h743_fails_the_verdict():
    fits = {"flash_bytes": mcu.FLASH_BYTES, "ram_bytes": mcu.RAM_BYTES}
    assert mcu._memory_problems(fits) == []
    too_big = mcu._memory_problems({"flash_bytes": 3_400_000, "ram_bytes": 1_100_000})
    assert len(too_big) == 2 and "3,400,000 B exceeds the STM32H743's 2,097,152 B" in too_big[0]


@pytest.mark.skipif(bool(mcu.missing_tools()),
                    reason=f"the Cortex-M7 check needs {mcu.PACKAGES}")
def test_an_image_beyond_the_board_shows_the_linkers_reason(tmp_path):
    graph = serialize.load(GOLDEN / "snn_c10_cortex-m7.v1.snn")
    write_sources(emit_c(graph, *selftest_cases(graph, 2)), tmp_path)
    (tmp_path / "blob.c").write_text("/* Generated by snncompile emit-c: do not edit. */\n"
                                     "const volatile char blob[5 << 20] = {1};\n")
    with pytest.raises(SnnCompileError, match="overflowed by"):
        mcu.report(tmp_path)


def test_emit_c_bounds_the_self_test(tmp_path, capsys):
    assert main(["emit-c", str(GOLDEN / "snn_c10_cortex-m7.v1.snn"), "-o", str(tmp_path / "o"),
                 "--selftest", "1000000"]) == 2
    assert "--selftest 1,000,000: at most 4,096" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _saturating_m7_graph():
    """A random SNN quantized for cortex-m7 and observations up to 1000x its calibration
    range: injections, currents and membranes at their 32-bit limits."""
    from snncompile.integer.quantize import quantize
    from snncompile.integer.targets import CORTEX_M7
    from tests.graphs import random_snn

    rng = np.random.default_rng(7)
    calibration = rng.normal(0, 1.5, (300, 5)).astype(np.float32)
    graph = quantize(random_snn(3, cuba=False, recurrent=False), CORTEX_M7, calibration)[0]
    obs = (rng.normal(0, 1.5, (12, 5)) * np.logspace(0, 3, 12)[:, None]).astype(np.float32)
    return graph, obs


@pytest.mark.skipif(bool(mcu.missing_tools()),
                    reason=f"the Cortex-M7 check needs {mcu.PACKAGES}")
@pytest.mark.parametrize("case", ["int32_membrane_saturates_symmetrically",
                                  "int32_lif_zero_fast_decay", "saturating random graph"])
def test_the_32_bit_kernels_are_bit_exact_on_the_emulated_cortex_m7(tmp_path, case):
    """The Cortex-M7 build runs the assembly kernels (LDM/STM rows, QSUB, SMLAL) that the host
    build replaces by plain C: its self-test checks them at the saturation edges."""
    if case.startswith("saturating"):
        graph, obs = _saturating_m7_graph()
    else:
        spec = next(c for c in INT_CASES if c.name == case)
        graph, obs = spec.build(), np.array([spec.obs], np.float32)
    expected = numpy_ref.run(graph, obs.astype(np.float64)).outputs
    write_sources(emit_c(graph, obs, expected), tmp_path)
    assert "snn_lif32_layer" in (tmp_path / "snn_policy.c").read_text()
    assert mcu.report(tmp_path)["selftest_mismatches"] == 0


@pytest.mark.parametrize("policy", ["snn_c10", "ann"])
def test_float_emitter_is_bit_exact_to_the_fixed_order_float32_reference(policy):
    from snncompile.lower import lower_sb3_zip

    graph = lower_sb3_zip(GOLDEN.parent.parent / "examples" / "policies" / f"{policy}.zip")
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        obs = data[f"{policy}/obs"].astype(np.float32)
    ref = numpy_ref.run_float32_sequential(graph, obs).outputs.astype(np.float64)
    ours = HostPolicy(graph).step_batch(obs)
    assert ours.tobytes() == ref.tobytes()
    blas = numpy_ref.run_float32(graph, obs).outputs  # BLAS order: equal to float rounding
    assert np.abs(ours - blas).max() < 1e-5


def test_naive_dense_port_computes_the_same_actions(tmp_path):
    from snncompile.lower import lower_sb3_zip

    graph = lower_sb3_zip(GOLDEN.parent.parent / "examples" / "policies" / "snn_c5.zip")
    obs, expected = selftest_cases(graph, 6)
    files = emit_c(graph, obs, expected, dense_spikes=True)
    assert "snn_add_float_row" not in files["snn_policy.c"].split("void snn_policy_reset")[1]
    assert HostPolicy(graph, files).selftest() == 0


def test_compiler_errors_show_the_error_line_not_the_include_chain():
    from snncompile.cbuild import first_error

    output = ("In file included from out/snn_policy.c:3:\n"
              "out/snn_fixedpoint.h:219:32: error: 'x' undeclared\ncc1: all warnings\n")
    assert first_error(output) == "out/snn_fixedpoint.h:219:32: error: 'x' undeclared"
    assert first_error("ld: cannot find -lm\n") == "ld: cannot find -lm"
    assert first_error("") == ""


def test_emit_c_and_mcu_refuse_what_they_cannot_build(tmp_path, capsys):
    graph = GOLDEN / "snn_c10_cortex-m7.v1.snn"
    assert main(["emit-c", str(graph), "-o", str(tmp_path / "a"), "--prefix", "9bad-name"]) == 2
    assert "--prefix '9bad-name': not a C identifier" in capsys.readouterr().err
    assert main(["emit-c", str(graph), "-o", str(tmp_path / "b"), "--prefix", "my_pol",
                 "--selftest", "2"]) == 0
    assert main(["mcu", str(tmp_path / "b")]) == 2
    assert "mcu builds the default API prefix" in capsys.readouterr().err
    assert main(["mcu", str(graph)]) == 2
    assert "a file; mcu takes the folder emit-c wrote" in capsys.readouterr().err
    assert main(["emit-c", str(GOLDEN / "snn_c10_loihi1.v1.snn"), "-o", str(tmp_path / "c"),
                 "--selftest", "2"]) == 0
    assert "was compiled for loihi1" in capsys.readouterr().err


def test_the_compile_report_gives_the_synapse_memory_the_c_stores():
    """placement's synapse_bytes per layer = sizeof of the layer's weight rows in the emitted C
    (16,384 B of pre-shifted int32 rows for a 64 x 64 layer on cortex-m7, not 4,096)."""
    import re

    from snncompile.integer.placement import place
    from snncompile.integer.targets import CORTEX_M7

    graph = place(serialize.load(GOLDEN / "snn_c10_cortex-m7.v1.snn"), CORTEX_M7)
    source = emit_c(graph, np.zeros((0, 20)), np.zeros((0, 4)))["snn_policy.c"]
    sizes = {"int32_t": 4, "int8_t": 1}
    for core in graph.attrs["placement"]["cores"]:
        inputs = [d for d in graph.inputs(core["node"]) if d.startswith("fc") and
                  re.search(rf"wt_{d}\[", source)]
        stored = 0
        for dense in inputs:
            ctype, rows, cols = re.search(rf"static const (\w+) wt_{dense}\[(\d+)\]\[(\d+)\]",
                                          source).groups()
            stored += sizes[ctype] * int(rows) * int(cols)
        assert core["synapse_bytes"] == stored, core
    assert [c["synapse_bytes"] for c in graph.attrs["placement"]["cores"]] == [0, 16384, 16384]


def _one_neuron_recurrence(sizes: list, cycles: int, reset: str) -> Graph:
    """A float MLP whose 1-neuron layer feeds itself over a delay of 1 (issue 33's two
    random-graph finds: 23-12-1, reset zero, C = 3; 17-1-8, C = 20)."""
    rng = np.random.default_rng(0)
    graph = Graph(policy_attrs(cycles, sizes[0], 2, {"kind": "snn", "network": "actor",
                                                     "file": "one-neuron-recurrence"}))
    prev = graph.add("obs", ops.Input(sizes[0]))
    for k, (a, b) in enumerate(zip(sizes, sizes[1:]), start=1):
        prev = graph.add(f"fc{k}", ops.Dense(rng.normal(0, 1, (b, a)),
                                             rng.normal(0.3, 0.2, b)), prev)
        layer = graph.add(f"lif{k}", ops.LIF(b, 0.9, 1.0, reset), prev)
        if b == 1:
            graph.add(f"rec{k}", ops.Dense(rng.normal(0, 1, (1, 1)), np.zeros(1)),
                      [(layer, 1)])
            graph.connect(f"rec{k}", layer)
        prev = layer
    graph.add("rate", ops.RateReadout(sizes[-1]), prev)
    graph.add("head", ops.Dense(rng.normal(0, 1, (2, sizes[-1])), np.zeros(2)), "rate")
    graph.add("action", ops.Output(2), "head")
    return graph


@pytest.mark.parametrize("sizes,cycles,reset", [([23, 12, 1], 3, "zero"),
                                                ([17, 1, 8], 20, "subtract")])
def test_a_one_neuron_layer_over_a_delay_builds_and_is_bit_exact(sizes, cycles, reset):
    """The delay ring of a 1-neuron layer is padded as its spike list is: gcc's
    -Warray-bounds (an error here) refused the unpadded hist_lif[1][1]."""
    from snncompile.api import compile_graph

    obs = np.random.default_rng(1).normal(0, 1, (64, sizes[0]))
    int_graph, _ = compile_graph(_one_neuron_recurrence(sizes, cycles, reset), "cortex-m7", obs)
    assert np.array_equal(backends.run("c", int_graph, obs).outputs,
                          backends.run("numpy-int", int_graph, obs).outputs)
