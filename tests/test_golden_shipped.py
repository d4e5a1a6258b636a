"""Golden pins of every shipped policy: integer targets bit for bit, float within a stated
number of ulps.

The goldens were written by tests/golden/make_golden.py on the code before the IR refactor
(one IR for many backends), on one machine (AVX-512 OpenBLAS kernels). They are change
detectors, not oracles: they say the numbers did not move. What is bit-exact on every machine:
the integer graphs (numpy-int, the chip backend, the emitted C) and the fixed-order float32
path (numpy-f32-seq, the emitted float C). What is not: the float64 and float32 BLAS paths,
whose summation order the BLAS library picks per CPU (on an AMD EPYC with OpenBLAS's Zen
kernels, 66-69 % of the float64 actions differ from these goldens, by at most 8 ulps of
max(1, |action|)). Those are compared within FLOAT_ULPS ulps of max(1, |action|)."""

from pathlib import Path

import numpy as np
import pytest

from snncompile.backends import numpy_ref
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import get_profile
from snncompile.ir import ops, serialize
from snncompile.lower import lower_sb3_zip

GOLDEN = Path(__file__).parent / "golden"
POLICIES = Path(__file__).parent.parent / "examples" / "policies"
INT_TARGETS = {"loihi1": {"reset": "zero"}, "loihi2": {}, "cortex-m7": {}}
SHIPPED = sorted(p.stem for p in POLICIES.glob("*.zip"))
# A sum of n terms reordered moves by at most (n - 1) eps sum |terms| (Higham, Accuracy and
# Stability of Numerical Algorithms, 2nd ed., eq. 4.4); with fan-ins of 64 and four layers
# 256 ulps is a loose bound that any changed op or weight still breaks by orders of magnitude.
FLOAT_ULPS = 256
with np.load(GOLDEN / "shipped_actions.npz") as _data:
    SPIKING = sorted({key.split("/")[0] for key in _data.files if key.endswith("/loihi2")})


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        return dict(data)


def _same_bits(actual: np.ndarray, expected: np.ndarray) -> bool:
    return actual.dtype == expected.dtype and actual.tobytes() == expected.tobytes()


def ulps_apart(actual: np.ndarray, expected: np.ndarray) -> float:
    """Largest |actual - expected| in units of the last place of max(1, |expected|), in the
    expected array's precision (actions are O(1): an absolute bound below 1 is the honest
    one, since a near-zero action carries the rounding of its O(1) terms)."""
    assert actual.dtype == expected.dtype and actual.shape == expected.shape
    unit = np.spacing(np.maximum(np.abs(expected), expected.dtype.type(1)))
    return float((np.abs(actual - expected) / unit).max())


def test_ulps_apart_measures_in_units_of_the_last_place():
    one = np.array([1.0, -3.0, 1e-9])
    assert ulps_apart(one, one) == 0.0
    moved = one + np.array([2 * np.spacing(1.0), 0.0, 4 * np.spacing(1.0)])
    assert ulps_apart(moved, one) == 4.0  # near zero: ulps of 1, not of 1e-9
    assert ulps_apart(np.float32([2.0]) + np.spacing(np.float32(2.0)), np.float32([2.0])) == 1.0


def test_every_shipped_policy_has_a_golden(golden):
    assert SHIPPED and all(f"{name}/float64" in golden for name in SHIPPED)
    assert set(SPIKING) == {n for n in SHIPPED if lower_sb3_zip(POLICIES / f"{n}.zip").cycles > 1}


@pytest.mark.parametrize("name", SHIPPED)
def test_float_actions_are_unchanged_within_rounding(golden, name):
    graph, obs = lower_sb3_zip(POLICIES / f"{name}.zip"), golden[f"{name}/obs"]
    assert ulps_apart(numpy_ref.run(graph, obs).outputs, golden[f"{name}/float64"]) <= FLOAT_ULPS
    assert ulps_apart(numpy_ref.run(graph, obs, np.float32).outputs,
                      golden[f"{name}/float32"]) <= FLOAT_ULPS


@pytest.mark.parametrize("target", INT_TARGETS)
@pytest.mark.parametrize("name", SPIKING)
def test_integer_actions_are_unchanged(golden, name, target):
    graph, obs = lower_sb3_zip(POLICIES / f"{name}.zip"), golden[f"{name}/obs"]
    int_graph = quantize(graph, get_profile(target), obs, INT_TARGETS[target])[0]
    assert _same_bits(numpy_ref.run(int_graph, obs).outputs, golden[f"{name}/{target}"])


@pytest.mark.parametrize("target", INT_TARGETS)
def test_version_1_integer_graphs_load_run_and_match_the_quantizer(golden, target):
    stored = serialize.load(GOLDEN / f"snn_c10_{target}.v1.snn")
    obs = golden["snn_c10/obs"]
    assert _same_bits(numpy_ref.run(stored, obs).outputs, golden[f"snn_c10/{target}"])
    fresh = quantize(lower_sb3_zip(POLICIES / "snn_c10.zip"), get_profile(target), obs,
                     INT_TARGETS[target])[0]
    assert fresh.nodes() == stored.nodes()
    assert all(ops.ops_equal(fresh.op(n), stored.op(n)) for n in stored.nodes())


@pytest.mark.parametrize("name", SHIPPED)
def test_fixed_order_float32_actions_are_the_same_bits_on_every_machine(golden, name):
    """numpy-f32-seq uses no BLAS: its goldens (tests/golden/make_seq_golden.py) hold bit for
    bit on any CPU, under any OPENBLAS_CORETYPE."""
    with np.load(GOLDEN / "shipped_f32seq.npz") as seq:
        expected = seq[name]
    graph = lower_sb3_zip(POLICIES / f"{name}.zip")
    actual = numpy_ref.run_float32_sequential(graph, golden[f"{name}/obs"]).outputs
    assert _same_bits(actual, expected)
