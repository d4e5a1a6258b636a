#!/usr/bin/env bash
# Recompute the figures docs/ quotes from the shipped policies (about an hour on 2 cores):
# eval tables (both start modes), check verdicts, the quantization table, the Loihi runs, the
# C backend in closed loop, the MCU table and the sample report. Run from the repository root:
#     bash examples/refresh_figures.sh
# Each JSON is written to a temporary name first and renamed when its command succeeded.
set -euo pipefail
SNN=.venv/bin/snncompile
PY=.venv/bin/python
P=examples/policies
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT

to() { local out=$1; shift; "$@" > "$out.part" && mv "$out.part" "$out"; }

for name in ann ann_gate snn_c10 snn_c10_gate snn_c5; do
    $PY examples/ship_policy.py --reevaluate "$name" --gate-start-eval
done
for name in ann ann_gate snn_c10 snn_c5; do
    $SNN compile "$P/$name.zip" -o "$TMP/$name.snn" > /dev/null
    to "$P/${name}_check.json" $SNN check "$TMP/$name.snn" --against "$P/$name.zip" \
        --episodes 1000 --json
done
for name in snn_c10 snn_c5; do
    $PY examples/quantization_table.py "$P/$name.zip" --episodes 1000
done
$SNN compile "$P/snn_c10.zip" -o "$TMP/m7.snn" --target cortex-m7 > /dev/null
for backend in c numpy-int; do
    to "$P/snn_c10_cortex-m7_eval_$backend.json" $SNN eval "$TMP/m7.snn" --backend "$backend" \
        --episodes 1000 --json
done
$SNN compile "$P/ann.zip" -o "$TMP/ann_m7.snn" --target cortex-m7 > /dev/null
for backend in c numpy-int; do
    to "$P/ann_cortex-m7_eval_$backend.json" $SNN eval "$TMP/ann_m7.snn" --backend "$backend" \
        --episodes 1000 --json
done
$SNN compile "$P/snn_c10.zip" -o "$TMP/l2.snn" --target loihi2 > /dev/null
$SNN compile "$P/snn_c10.zip" -o "$TMP/l1.snn" --target loihi1 --allow-approx reset=zero \
    > /dev/null
for t in l2:loihi2 l1:loihi1; do
    graph=$TMP/${t%%:*}.snn target=${t##*:}
    to "examples/loihi/snn_c10_${target}_aligned.json" $SNN simulate "$graph" --episodes 100 \
        --verify --json
    for window in extend truncate; do
        to "examples/loihi/snn_c10_${target}_hw_$window.json" $SNN simulate "$graph" \
            --episodes 100 --timing hardware --window "$window" --json
    done
done
to "examples/loihi/snn_c10_loihi2_hw_truncate_sanafe_chip.json" $SNN simulate "$TMP/l2.snn" \
    --episodes 100 --timing hardware --window truncate --energy-table sanafe --readout chip --json
$PY examples/mcu_table.py
$SNN demo --out examples/report
