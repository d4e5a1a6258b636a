"""Writes tests/golden/shipped_actions.npz and the version-1 integer graphs of snn_c10.

Run once, on the code BEFORE a refactor: the golden test then pins every shipped policy's actions
(float64, float32 and each integer target) bit for bit. Re-running it after a change would
defeat its purpose; do so only when a policy is re-shipped, and say so in the commit. A newly
shipped policy gets its entries with --add NAME, which leaves every other entry as it is.

    python tests/golden/make_golden.py [--add NAME]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from snncompile.backends import numpy_ref
from snncompile.flight.compare import recorded_observations
from snncompile.flight.evaluate import load_sb3_policy
from snncompile.integer.quantize import quantize
from snncompile.integer.targets import get_profile
from snncompile.ir import serialize
from snncompile.lower import lower_sb3_zip

HERE = Path(__file__).parent
POLICIES = HERE.parent.parent / "examples" / "policies"
OBSERVATIONS = 256
INT_TARGETS = {"loihi1": {"reset": "zero"}, "loihi2": {}, "cortex-m7": {}}


def main(only: list[str] | None = None) -> None:
    golden = {}
    if only:  # keep what is pinned; add the named policies' entries
        with np.load(HERE / "shipped_actions.npz") as data:
            golden = {k: data[k] for k in data.files if k.split("/")[0] not in only}
    paths = [POLICIES / f"{name}.zip" for name in only] if only else \
        sorted(POLICIES.glob("*.zip"))
    for path in paths:
        obs = recorded_observations(load_sb3_policy(path), OBSERVATIONS, seed=7)
        graph = lower_sb3_zip(path)
        golden[f"{path.stem}/obs"] = obs
        golden[f"{path.stem}/float64"] = numpy_ref.run(graph, obs).outputs
        golden[f"{path.stem}/float32"] = numpy_ref.run(graph, obs, np.float32).outputs
        if graph.cycles == 1:
            continue
        for target, allow in INT_TARGETS.items():
            int_graph = quantize(graph, get_profile(target), obs, allow)[0]
            golden[f"{path.stem}/{target}"] = numpy_ref.run(int_graph, obs).outputs
            if path.stem == "snn_c10":
                serialize.save(int_graph, HERE / f"snn_c10_{target}.v1.snn")
    np.savez_compressed(HERE / "shipped_actions.npz", **golden)


if __name__ == "__main__":
    main(sys.argv[2:] if sys.argv[1:2] == ["--add"] else None)
