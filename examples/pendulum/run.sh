#!/bin/sh
# The Pendulum-v1 worked example: the shipped SNN C = 10 (examples/pendulum/pendulum_snn_c10.zip,
# trained by `snncompile train --policy snn --cycles 10 --timesteps 3e5 --env Pendulum-v1
# --out examples/pendulum/snn_c10`) compiled for loihi2 and cortex-m7 and flown 100 episodes on
# every backend; writes examples/pendulum/*.json. Run from the repository root.
set -e
S=${SNNCOMPILE:-.venv/bin/snncompile}
P=examples/pendulum/pendulum_snn_c10.zip
D=examples/pendulum
$S eval $P --episodes 100 --json > $D/eval_torch.json
$S compile $P --target loihi2 -o $D/pendulum_loihi2.snn > /dev/null
$S compile $P --target cortex-m7 -o $D/pendulum_cortex-m7.snn > /dev/null
$S eval $D/pendulum_loihi2.snn --backend numpy-int --episodes 100 --json > $D/eval_loihi2_numpy-int.json
$S simulate $D/pendulum_loihi2.snn --episodes 100 --verify --json > $D/simulate_loihi2_aligned.json
$S simulate $D/pendulum_loihi2.snn --episodes 100 --timing hardware --json > $D/simulate_loihi2_hardware.json
$S eval $D/pendulum_cortex-m7.snn --backend numpy-int --episodes 100 --json > $D/eval_cortex-m7_numpy-int.json
$S eval $D/pendulum_cortex-m7.snn --backend c --episodes 100 --json > $D/eval_cortex-m7_c.json
$S emit-c $D/pendulum_cortex-m7.snn -o $D/pendulum_c > /dev/null
if command -v arm-none-eabi-gcc > /dev/null && command -v qemu-system-arm > /dev/null; then
  $S mcu $D/pendulum_c --control-hz 20 --json > $D/mcu_cortex-m7.json
fi
rm -rf $D/pendulum_c
