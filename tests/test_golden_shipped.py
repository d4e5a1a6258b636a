"""Golden pins of every shipped policy: actions bit for bit, float and each integer target.

The goldens were written by tests/golden/make_golden.py on the code before the IR refactor
(one IR for many backends); this file must pass unchanged on every later version."""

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
with np.load(GOLDEN / "shipped_actions.npz") as _data:
    SPIKING = sorted({key.split("/")[0] for key in _data.files if key.endswith("/loihi2")})


@pytest.fixture(scope="module")
def golden():
    with np.load(GOLDEN / "shipped_actions.npz") as data:
        return dict(data)


def _same_bits(actual: np.ndarray, expected: np.ndarray) -> bool:
    return actual.dtype == expected.dtype and actual.tobytes() == expected.tobytes()


def test_every_shipped_policy_has_a_golden(golden):
    assert SHIPPED and all(f"{name}/float64" in golden for name in SHIPPED)
    assert set(SPIKING) == {n for n in SHIPPED if lower_sb3_zip(POLICIES / f"{n}.zip").cycles > 1}


@pytest.mark.parametrize("name", SHIPPED)
def test_float_actions_are_unchanged(golden, name):
    graph, obs = lower_sb3_zip(POLICIES / f"{name}.zip"), golden[f"{name}/obs"]
    assert _same_bits(numpy_ref.run(graph, obs).outputs, golden[f"{name}/float64"])
    assert _same_bits(numpy_ref.run(graph, obs, np.float32).outputs, golden[f"{name}/float32"])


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
