"""The frontier's table and verdict from hand-made points (its measuring runs the same
commands the rest of the suite checks: flights, the chip backend, the MCU build), the line
through the points computed by hand, and the command's refusals."""

import pytest

from snncompile.cli import main
from snncompile.demo import frontier


def _point(weight, reward, synops, instructions, steps=1_000_000):
    return {"point": {"weight": weight, "cycles": 10, "episodes": 100}, "steps": steps,
            "flight": {"mean_reward": reward, "sem_reward": 1.0, "crash_rate": 8.0,
                       "crash_rate_se": 2.7},
            "loihi2": {"synops": synops, "spikes": synops / 60, "energy_j": 500e-9,
                       "latency_s": 50e-6, "table": "loihi2-estimate"},
            "cortex_m7": {"instructions": instructions, "instructions_worst_case": 240_000,
                          "energy_j": instructions * 0.85e-9, "verdict": "PASS"}}


ANN = {"policy": "examples/policies/ann.zip",
       "flight": {"mean_reward": 60.9, "sem_reward": 1.9, "crash_rate": 7.0},
       "cortex_m7": {"instructions": 28_000, "instructions_worst_case": 28_000}}


def test_weight_tags_match_the_run_folders():
    assert frontier.weight_tag(3e-5) == "3e-5" and frontier.weight_tag(1e-4) == "1e-4"
    assert frontier.weight_tag(3e-4) == "3e-4" and frontier.weight_tag(0.001) == "1e-3"


def test_the_verdict_names_the_closest_point_and_the_floor_no_weight_lowers():
    """Points on instructions = 40,000 + 2 x synops: the line's floor (40,000) is above the
    ANN's 28,000, so no energy weight at this C and width beats it."""
    points = [_point(0, 61.8, 15_000, 70_000), _point(3e-5, 62.6, 11_000, 62_000),
              _point(1e-4, 60.0, 7_000, 54_000)]
    text = frontier.verdict(points, ANN)
    assert "W = 0.0001, C = 10, 54,000 instructions per step on average (1.93x the ANN's" in text
    assert "each synaptic op costs about 2.0 instructions and a step without any costs " \
        "40,000, already 1.43x the ANN" in text
    assert "no energy weight beats it" in text
    table = frontier.markdown(points, ANN)
    assert "| 0.0001 | 1,000,000 | 60.00 +- 1.00 | 8 | 7,000 | 117 | 500 | 54,000 / 240,000 |" \
        in table
    assert "| int8 ANN (ann.zip) | - | 60.90 +- 1.90 | 7 | - | - | - | 28,000 / 28,000 |" in table


def test_below_the_ann_the_verdict_gives_the_synaptic_ops_needed():
    """instructions = 10,000 + 2 x synops: matching 28,000 needs 9,000 synaptic ops."""
    points = [_point(0, 61.8, 15_000, 40_000), _point(1e-4, 61.0, 12_000, 34_000)]
    assert "at most 9,000 synaptic ops per step at C = 10 (the best point has 12,000)" in \
        frontier.verdict(points, ANN)
    beaten = [_point(3e-4, 59.0, 8_000, 26_000)]
    assert frontier.verdict(beaten, ANN).endswith("It beats the ANN on average.")


@pytest.mark.parametrize("args, message", [
    (["--energy-weights", "0,x"], "expected numbers like 0,3e-5,1e-4"),
    (["--energy-weights", "1e-4,1e-4"], "distinct finite weights >= 0"),
    (["--energy-weights", "-1"], "distinct finite weights >= 0"),
    (["--init", "README.md"], "--init README.md: not a policy zip"),
    (["--init", "examples/policies/snn_c5.zip"], "of C = 5, not an SNN policy of C = 10"),
])
def test_frontier_refuses_bad_options_in_one_line(capsys, args, message):
    assert main(["frontier", *args, "--no-train"]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert message in line


def test_frontier_measures_the_init_policy_and_writes_its_files(tmp_path, capsys, monkeypatch):
    """W = 0 only (the init policy, no training), the MCU left out (its build and QEMU run are
    tested in test_c_backend): the table's row holds the flight and the loihi2 figures."""
    import json

    from snncompile.backends.c import mcu

    monkeypatch.setattr(mcu, "missing_tools", lambda: ["qemu-system-arm"])
    assert main(["frontier", "--energy-weights", "0", "--episodes", "2", "--no-train", "--out",
                 str(tmp_path)]) == 0
    data = json.loads((tmp_path / "frontier" / "frontier.json").read_text())
    (point,) = data["points"]
    assert point["point"]["weight"] == 0 and point["steps"] == 0
    assert 10_000 < point["loihi2"]["synops"] < 25_000  # the shipped SNN C = 10's activity
    assert point["cortex_m7"] == {"missing": ["qemu-system-arm"]}
    assert data["verdict"] == "The Cortex-M7 was not measured (no ARM toolchain / QEMU)."
    assert (tmp_path / "frontier" / "frontier.png").stat().st_size > 10_000
    assert "| 0 | 0 |" in (tmp_path / "frontier" / "frontier.md").read_text()
