"""Float vs integer flight of one policy on every target: the table of the quantization issue.

    python examples/quantization_table.py examples/policies/snn_c10.zip [--episodes 1000]
        [--out FILE]

Compiles the policy for loihi2, cortex-m7 and loihi1 (reset approximated), flies each integer
graph and the float graph on the same seeded episodes, and writes
examples/policies/<name>_quantization.json (reports included; --out FILE writes FILE instead).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from snncompile.backends import numpy_ref
from snncompile.flight.evaluate import calibration_observations, fly_episodes, summarize
from snncompile.integer import report as quant_report
from snncompile.integer import targets
from snncompile.lower import lower_sb3_zip

TARGETS = {"loihi2": {}, "cortex-m7": {}, "loihi1": {"reset": "zero"}}


def _row(table: dict) -> dict:
    return {k: table[k] for k in ("mean_reward", "crash_rate", "mean_gates", "mean_speed")}


def main(policy: Path, episodes: int, calibrate: int, out: Path | None = None) -> dict:
    """Fly float and every integer target; returns and writes the comparison (to out, by
    default <policy>_quantization.json next to the policy)."""
    graph = lower_sb3_zip(policy)
    float_ctl = numpy_ref.make_controller(graph)
    obs = calibration_observations(float_ctl, calibrate)
    result = {"policy": policy.name, "episodes": episodes,
              "float": _row(summarize(fly_episodes(float_ctl, episodes)[0]))}
    for name, allow in TARGETS.items():
        int_graph, report = quant_report.compile_integer(graph, targets.get_profile(name), obs,
                                                         allow, numpy_ref.run)
        row = _row(summarize(fly_episodes(numpy_ref.make_int_controller(int_graph),
                                          episodes)[0]))
        row["reward_rel_diff"] = abs(row["mean_reward"] - result["float"]["mean_reward"]) / \
            max(abs(result["float"]["mean_reward"]), 1e-9)
        row["crash_rate_diff_points"] = row["crash_rate"] - result["float"]["crash_rate"]
        result[name] = {**row, "report": report}
        print(f"{name:>10}: {json.dumps(row)}")
    print(f"{'float':>10}: {json.dumps(result['float'])}")
    out = out or policy.with_name(policy.stem + "_quantization.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", type=Path)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--calibrate-episodes", type=int, default=50)
    parser.add_argument("--out", type=Path,
                        help="JSON to write (default: <policy>_quantization.json beside it)")
    args = parser.parse_args()
    main(args.policy, args.episodes, args.calibrate_episodes, args.out)
