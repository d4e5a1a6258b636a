"""The demo report's verdict paragraphs, from hand-made rows: the deltas against float and
their standard errors computed by hand, the flags where a drop exceeds its SE, the MCU's
guaranteed rate and the comparison with the ANN on the same MCU."""

import math

from snncompile.demo.report import markdown, verdict_paragraphs
from snncompile.demo.run import Row


def _flight(reward, sem, crash, crash_se, gates=40.0):
    return {"mean_reward": reward, "sem_reward": sem, "crash_rate": crash,
            "crash_rate_se": crash_se, "mean_gates": gates, "mean_speed": 7.5}


ROWS = [
    Row("snn", "numpy", "float", _flight(64.0, 1.0, 5.0, 2.0)),
    Row("snn", "numpy-int", "loihi1", _flight(56.0, 2.0, 10.0, 3.0, 32.0)),
    Row("snn", "chip (aligned)", "loihi1", _flight(56.0, 2.0, 10.0, 3.0, 32.0),
        hardware={"latency_s": 32e-6, "max_control_hz": 31_250.0, "energy_j": 464e-9}),
    Row("snn", "c", "cortex-m7", _flight(63.5, 1.0, 5.0, 2.0),
        hardware={"latency_s": 142e-6, "max_control_hz": 7_042.0, "energy_j": 57.8e-6,
                  "guaranteed_control_hz": 1_995.0}),
    Row("ann", "numpy", "float", _flight(61.4, 1.0, 5.0, 2.0)),
    Row("ann", "c", "cortex-m7-float", _flight(61.4, 1.0, 5.0, 2.0),
        hardware={"latency_s": 128e-6, "max_control_hz": 7_825.0, "energy_j": 52.1e-6}),
]


def test_each_target_gets_its_deltas_with_standard_errors_and_a_flag_beyond_them():
    snn, ann, against = verdict_paragraphs(ROWS)
    se = math.hypot(2.0, 1.0)  # the two rewards' standard errors in quadrature: 2.24
    assert f"reward 56.00 (-8.00 +- {se:.2f})" in snn
    assert "numpy-int (loihi1) = chip (aligned) (loihi1): **reward" in snn  # one flight
    assert "worse than float beyond its standard error**" in snn
    assert f"reward 63.50 (-0.50 +- {math.hypot(1, 1):.2f}), crashes 5 % (+0 +- 3 pp): " \
        "within its standard error of float" in snn
    assert "1,995 Hz guaranteed (its worst case)" in snn and "142 us per step" in snn
    assert "within its standard error" in ann
    # 57.8 / 52.1 = 1.11: the SNN costs more on the MCU; 52.1 uJ / 464 nJ = 112x less on a chip
    assert "snn 1.11x its energy on the Cortex-M7 and 112x less on the mesh chips" in against


def test_the_report_opens_with_the_verdict():
    text = markdown(ROWS, 20, "")
    lines = text.splitlines()
    assert lines[0].startswith("# snncompile demo")
    assert lines[2] == "## Verdict (20 episodes a row; +- one standard error)"
    assert lines[4].startswith("**snn** (float graph: reward 64.00 +- 1.00, crashes 5 %)")
    assert text.index("## Verdict") < text.index("## How the figures were made") < \
        text.index("| policy |")


def test_the_cost_table_puts_each_snn_beside_the_int8_ann_on_the_mcu():
    """Ratios by hand: 57.8 uJ / 24 uJ = 2.41; 464 nJ / 24 uJ = 0.0193."""
    from snncompile.demo.report import cost_table

    int8 = Row("ann", "c", "cortex-m7", _flight(61.4, 1.0, 5.0, 2.0),
               hardware={"latency_s": 59e-6, "max_control_hz": 17_000.0, "energy_j": 24e-6,
                         "instructions": 28_261, "instructions_worst_case": 28_280,
                         "guaranteed_control_hz": 16_970.0})
    snn_mcu = Row("snn", "c", "cortex-m7", _flight(63.5, 1.0, 5.0, 2.0),
                  hardware=dict(ROWS[3].hardware, instructions=71_060,
                                instructions_worst_case=240_561))
    lines = cost_table([ROWS[2], snn_mcu, int8])
    assert "| snn | c on cortex-m7 | 71,060, 240,561 | 142 us | 1,995 Hz | 57.8 uJ | 2.41x |" \
        in lines
    assert "| snn | chip (aligned) on loihi1 | - | 32 us | - | 464 nJ | 0.0193x |" in lines
    assert cost_table(ROWS) == []  # no int8 ANN on the MCU: no table


def test_the_target_training_table_puts_post_training_beside_target_trained_by_hand():
    """Losses by hand against snn's float graph (64.0 +- 1.0): post-training 56.0 +- 2.0 ->
    loss +8.00 +- 2.24; trained 63.0 +- 1.0 -> loss +1.00 +- 1.41."""
    from snncompile.demo.report import target_training_table

    trained = Row("snn_l1", "numpy-int", "loihi1", _flight(63.0, 1.0, 6.0, 2.0))
    lines = target_training_table(ROWS + [trained], {"snn_l1": ("loihi1", "snn")})
    assert "| loihi1 | numpy-int | 56.00 (loss +8.00 +- 2.24), 10.0 % crashes | snn_l1: 63.00 " \
        "(loss +1.00 +- 1.41), 6.0 % crashes |" in lines
    assert target_training_table(ROWS, {"snn_l1": ("loihi1", "snn")}) == []
    assert "Post-training quantization against training" in markdown(
        ROWS + [trained], 20, "", {"snn_l1": ("loihi1", "snn")})
