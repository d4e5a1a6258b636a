"""Writes tests/golden/shipped_f32seq.npz: every shipped policy's actions on the fixed-order
float32 path (numpy-f32-seq, the oracle of the emitted float C), on the observations of
shipped_actions.npz.

This path uses no BLAS (elementwise IEEE float32 multiplies and adds in a stated order), so its
bits are the same on every CPU; the golden test pins them bit for bit. Like make_golden.py it is
a change detector written by the code it pins: re-run it only when a policy is re-shipped
(--add NAME: only a newly shipped policy's entry, the others as they are).

    python tests/golden/make_seq_golden.py [--add NAME]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from snncompile.backends import numpy_ref
from snncompile.lower import lower_sb3_zip

HERE = Path(__file__).parent
POLICIES = HERE.parent.parent / "examples" / "policies"


def main(only: list[str] | None = None) -> None:
    with np.load(HERE / "shipped_actions.npz") as data:
        observations = {key: data[key] for key in data.files if key.endswith("/obs")}
    golden = {}
    if only:
        with np.load(HERE / "shipped_f32seq.npz") as data:
            golden = {k: data[k] for k in data.files if k not in only}
    paths = [POLICIES / f"{name}.zip" for name in only] if only else \
        sorted(POLICIES.glob("*.zip"))
    for path in paths:
        obs = observations[f"{path.stem}/obs"]
        golden[path.stem] = numpy_ref.run_float32_sequential(lower_sb3_zip(path), obs).outputs
    np.savez_compressed(HERE / "shipped_f32seq.npz", **golden)


if __name__ == "__main__":
    main(sys.argv[2:] if sys.argv[1:2] == ["--add"] else None)
