"""Hardware target profiles as data: arithmetic, limits, features and energy/time tables.

Every number cites its source:
[Davies18] Davies et al., "Loihi: a neuromorphic manycore processor", IEEE Micro 38(1), 2018
           (Table 2: energy and time per event, pre-silicon, 0.75 V).
[Lava]     Lava's bit-accurate LIF model (lava proc/lif/models.py, PyLifModelBitAcc): 24-bit u
           and v, 12-bit decays, <<6 on input and threshold, u wraps, v saturates.
[SANAFE]   Boyle et al., IEEE TCAD 2025, SANA-FE arch/loihi.yaml (silicon-calibrated Loihi).
[Intel21]  Intel Loihi 2 brief 2021; Orchard et al., SiPS 2021.
[ST]       STM32H743 (Cortex-M7, 480 MHz) facts; INDIflight compiler flags.
[Horowitz] Horowitz, ISSCC 2014, 45 nm arithmetic and memory energies.
[CMSIS-NN] ARM CMSIS-NN (arm_nn_vec_mat_mult_t_s8, arm_nn_requantize) and TFLite's int8
           quantization spec: the int8 ANN kernels of the Cortex-M targets.
[S2]       SpiNNaker2 datasheet v0.03 (Manchester, 2021): 152 Arm Cortex-M4F processing
           elements, each with 128 KB of local code and data memory; SpiNNakerManchester
           SpiNNMachine, spinn_machine/version/version_spin2.py: the 152 PEs as quads of 4 at
           QPE coordinates x 1-7, y 1-6 (38 QPEs), clock speeds 150 and 300 MHz.
[sPyNNaker] SpiNNakerManchester sPyNNaker: neural_modelling/src/common/maths-util.h (state
           in s16.15 fixed point, a 32-bit accum), neural_modelling/src/neuron/synapse_row.h
           (SYNAPSE_WEIGHT_BITS 16), spynnaker/pyNN/utilities/constants.py (at most 256 neurons
           per core, POP_TABLE_MAX_ROW_LENGTH); SpiNNaker software steps neurons on a timer tick,
           machine_time_step = 1000 us in SpiNNakerManchester's front-end examples.

What a profile says its chip can do, and who reads it: family (reports, the Lava export, the
demo), neuron_kinds (quantize, design rules), reset_modes (quantize, design rules), the widths
and encodings below (quantize, design rules), the core and mesh limits (placement; `mesh`: the
chip backend's many-core model runs the profile), int8_ann (quantize), energy_tables and
energy (pricing). The encodings are general: bias_exp_bits = 0 is a plain saturating integer
bias, threshold_shift = 0 any integer threshold.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

from snncompile.errors import SnnCompileError
from snncompile.integer.energy import EventCost


@dataclass(frozen=True)
class TargetProfile:
    """One compilation target. Integer profiles quantize; float profiles keep float32."""

    name: str
    integer: bool
    # the hardware, every value given by each profile (none is a default: a profile that
    # forgets one fails to construct instead of taking another chip's)
    family: str  # what kind of chip: "loihi", "spinnaker" or "cortex-m"
    weight_bits: int
    current_bits: int  # synaptic current u (wraps)
    v_bits: int  # membrane (saturates)
    input_shift: int  # Loihi: u += input << 6 [Lava]
    stream_input_bits: int  # a stream's input per timestep (Loihi: 16-bit synaptic a_in [Lava])
    threshold_shift: int  # Loihi: thr = mant << 6, so thresholds are multiples of 64 [Lava]
    threshold_mant_bits: int  # unsigned threshold mantissa (Loihi: 17 [Davies18])
    bias_mant_bits: int  # signed bias mantissa, bias = mant << exp (Loihi: 13, 3 [Davies18])
    bias_exp_bits: int
    reset_modes: tuple
    neurons_per_core: int
    input_axons_per_core: int
    output_axons_per_core: int
    synapse_memory_bits: int
    cores_per_chip: int
    cores_per_tile: int  # Loihi 1: 32 tiles of 4 cores [SANAFE]
    mesh_tiles_x: int  # tiles per mesh row (Loihi 1: an 8 x 4 tile mesh assumed for 32 tiles)
    core_per_layer: bool  # neuromorphic: layers on their own cores; MCU: one CPU for all
    first_layer_on: str  # where W1 x + b1 of the float observation is computed
    # the snncompile.ir.neurons kinds the chip runs; None: programmable neurons (microcode or
    # software) that run every kind of the table
    neuron_kinds: tuple | None = None
    per_channel_weights: bool = False
    # a graded spike's payload: a neuron's spike count in one message (0: one-bit messages; a
    # kind firing counts, multispike-lif, then needs repeated_spikes to run on the chip)
    graded_spike_bits: int = 0
    # a spike count of k sent as k one-bit messages (software neurons that send one packet per
    # spike); with graded_spike_bits, what lets a chip run a kind firing counts
    repeated_spikes: bool = False
    int8_ann: bool = False  # ANNs (Dense, ReLU) compile to int8 ops (TFLite/CMSIS-NN scheme)
    sources: tuple = ()
    energy: dict = field(default_factory=dict)
    # the per-event tables of integer/energy.py that price this chip's events, its own first
    # (every table prices any Loihi-family chip; one that describes another is labelled)
    energy_tables: tuple = ()
    # a CPU's measured cost of the C backend's kernels: instructions per synaptic op and per
    # spike (the energy-aware training's estimate, training/energy_cost.py)
    kernel_fit: dict = field(default_factory=dict)
    notes: str = ""

    def runs(self, kind: str) -> bool:
        """Whether the chip runs neurons of this kind (snncompile.ir.neurons)."""
        return self.neuron_kinds is None or kind in self.neuron_kinds

    @property
    def carries_spike_counts(self) -> bool:
        """Whether a neuron's spike count reaches its synapses: in one graded message, or as
        that many one-bit messages."""
        return bool(self.graded_spike_bits) or self.repeated_spikes

    @property
    def mesh(self) -> bool:
        """Neuron layers on cores of their own, the cores on a 2-D mesh of tiles (a
        neuromorphic chip: the chip backend's model runs it); False: one CPU."""
        return self.integer and self.core_per_layer


# Loihi 1's hardware [Davies18, Lava, SANAFE]; Loihi 2 takes the ones it has not published
_LOIHI1_HARDWARE = dict(
    family="loihi", weight_bits=8, current_bits=24, v_bits=24, input_shift=6,
    stream_input_bits=16, threshold_shift=6, threshold_mant_bits=17, bias_mant_bits=13,
    bias_exp_bits=3, neurons_per_core=1024, input_axons_per_core=4096,
    output_axons_per_core=4096, synapse_memory_bits=128 * 1024 * 8, cores_per_chip=128,
    cores_per_tile=4, mesh_tiles_x=8, core_per_layer=True, first_layer_on="host")

LOIHI1 = TargetProfile(
    name="loihi1", integer=True, **_LOIHI1_HARDWARE, reset_modes=("zero",),
    neuron_kinds=("lif", "cuba-lif"),
    energy_tables=("davies2018", "sanafe", "loihi2-estimate"),
    sources=("Davies18", "Lava", "SANAFE"),  # per-event energy tables: integer/energy.py
    notes="Loihi 1 resets v to 0 on a spike: no subtract reset [Davies18, Lava]; its "
          "compartments are fixed CUBA neurons (a LIF is one with u = the input). 128 cores, "
          "1024 compartments, 4096 in/out axons, 128 KB synapse memory per core [Davies18].")

LOIHI2 = TargetProfile(
    name="loihi2", integer=True,
    # widths, encodings, axons and the mesh as Loihi 1's (assumed: not published for Loihi 2)
    **{**_LOIHI1_HARDWARE, "neurons_per_core": 8192, "first_layer_on": "embedded-x86"},
    reset_modes=("subtract", "zero"), graded_spike_bits=24,
    energy_tables=("loihi2-estimate", "davies2018", "sanafe"),
    sources=("Intel21",),
    notes="Programmable (microcode) neurons allow subtract reset; graded spikes up to 24 bits; "
          "8192 neurons per core, 128 cores, 6 embedded x86 cores [Intel21]. Synapse memory per "
          "core is not published; 128 KB (Loihi 1) is assumed. A convolution's kernels are "
          "assumed stored once per core for the output channels it holds (shared weights; no "
          "published figure for how Loihi 2 stores them).")

CORTEX_M7 = TargetProfile(
    name="cortex-m7", integer=True, family="cortex-m", weight_bits=8,
    per_channel_weights=True, current_bits=32, v_bits=32, stream_input_bits=16,
    reset_modes=("subtract", "zero"), cores_per_tile=1, mesh_tiles_x=1,  # (one CPU)
    input_shift=8, threshold_shift=0, threshold_mant_bits=30, bias_mant_bits=32, bias_exp_bits=0,
    neurons_per_core=1 << 20, input_axons_per_core=1 << 20, output_axons_per_core=1 << 20,
    synapse_memory_bits=128 * 1024 * 8, cores_per_chip=1, core_per_layer=False,
    first_layer_on="mcu-fpu", int8_ann=True, sources=("ST", "Horowitz", "CMSIS-NN"),
    # the C backend's 32-bit kernels on the emulated Cortex-M7: one least-squares fit over the
    # 64 self-test steps of the shipped integer SNNs C = 10 and C = 5 (examples/mcu_table.py,
    # QEMU mps2-an500, -icount shift=0, measured 2026-12-17); per spike: the list entry and
    # the readout count
    kernel_fit={"instructions_per_synop": 1.98, "instructions_per_spike": 13.6},
    energy={"cpu_cycle": EventCost(850.0, 1e9 / 480e6, "core",
                                   "estimate: 0.35-0.5 W at 480 MHz, 0.7-1.0 nJ per cycle "
                                   "(ST DS12110 to be checked)", True)},
    notes="STM32H743: 2 MB flash, 1 MB RAM (128 KB DTCM holds weights and state); int8 "
          "weights with per-channel scales, int32 state; layer 1 in float32 on the FPU [ST]. "
          "ANNs: int8 activations and weights, int32 accumulators, SMLAD kernels [CMSIS-NN].")

CORTEX_M7_FLOAT = TargetProfile(
    name="cortex-m7-float", integer=False, family="cortex-m", weight_bits=32,
    per_channel_weights=False, current_bits=32, v_bits=32, input_shift=0, stream_input_bits=16,
    threshold_shift=0, threshold_mant_bits=17, bias_mant_bits=13, bias_exp_bits=3,
    reset_modes=("subtract", "zero"), cores_per_chip=1, cores_per_tile=1, mesh_tiles_x=1,
    core_per_layer=False,  # (float32 throughout: the threshold and bias encodings unused)
    neurons_per_core=1 << 20, input_axons_per_core=1 << 20, output_axons_per_core=1 << 20,
    synapse_memory_bits=1024 * 1024 * 8, first_layer_on="mcu-fpu", sources=("ST",),
    energy=CORTEX_M7.energy,
    notes="float32 throughout on the FPU (fpv5-d16), as the paper's deployment [ST].")

SPINNAKER2 = TargetProfile(
    name="spinnaker2", integer=True, family="spinnaker", weight_bits=16,
    current_bits=32, v_bits=32, input_shift=0, stream_input_bits=16, core_per_layer=True,
    threshold_shift=0, threshold_mant_bits=31,
    bias_mant_bits=32, bias_exp_bits=0, reset_modes=("subtract", "zero"),
    neurons_per_core=256, input_axons_per_core=1 << 20, output_axons_per_core=1 << 20,
    synapse_memory_bits=128 * 1024 * 8, cores_per_chip=152, cores_per_tile=4, mesh_tiles_x=7,
    first_layer_on="host", energy_tables=("spinnaker2-keras-spiking",), repeated_spikes=True,
    sources=("S2", "sPyNNaker"),
    notes="One SpiNNaker2 chip: 152 Cortex-M4F processing elements (PEs) with 128 KB each for "
          "code and data, in quads (QPEs) of 4 on a 7-wide grid of 38 QPEs [S2]. Neurons are "
          "software: 32-bit state (s16.15 in sPyNNaker), 16-bit synaptic weights, at most 256 "
          "neurons per PE [sPyNNaker]; either reset is code. No per-core axon table (routing by "
          "multicast keys, 16,384 router entries per chip [S2]): the axon limits are left open. "
          "The 128 KB also holds the PE's code, so the synapse memory check is an upper bound. "
          "Layer 1 of the float observation is computed by the host here, as for Loihi. A spike "
          "count of k (multi-spike neurons) is sent as k multicast packets, one per spike as "
          "sPyNNaker sends them (an assumption: sPyNNaker's own neurons fire at most once a "
          "timestep). Convolutions keep each kernel once per PE, as sPyNNaker's local-only "
          "convolution does (neural_modelling/src/neuron/local_only/local_only_conv_impl.c: "
          "a connector's kernel in DTCM, applied per incoming spike; a pool before it folds "
          "into the spike's coordinates) [sPyNNaker].")

PROFILES = {p.name: p for p in (LOIHI1, LOIHI2, CORTEX_M7, CORTEX_M7_FLOAT, SPINNAKER2)}


def family(name: str) -> tuple:
    """The names of the profiles of one family, in PROFILES order ("loihi": the chips the
    chip backend simulates)."""
    return tuple(p.name for p in PROFILES.values() if p.family == name)


def mesh_chips() -> tuple:
    """The names of the integer profiles whose chip is a mesh of cores (`mesh`): what the
    chip backend's model simulates."""
    return tuple(p.name for p in PROFILES.values() if p.mesh)


def reset_approximation(target: str) -> dict | None:
    """{"reset": "zero"} on a chip with no subtract reset (loihi1): the approximation a
    post-training compile makes there (as `compile --allow-approx reset=zero`); None on the
    others."""
    modes = get_profile(target).reset_modes
    return {"reset": "zero"} if "subtract" not in modes and "zero" in modes else None


def integer_targets() -> tuple:
    """The names of the integer profiles (what `compile --target` makes integer graphs for)."""
    return tuple(p.name for p in PROFILES.values() if p.integer)


def in_words(names) -> str:
    """Names as a message lists them: "a", "a or b", "a, b or c"."""
    names = list(names)
    return " or ".join(names) if len(names) < 3 else f"{', '.join(names[:-1])} or {names[-1]}"


def get_profile(name: str) -> TargetProfile:
    """Profile by name; an unknown name gets the nearest known one and the list of them."""
    if name not in PROFILES:
        near = difflib.get_close_matches(str(name).lower(), [*PROFILES, "float"], n=1)
        hint = f" (did you mean {near[0]}?)" if near else ""
        raise SnnCompileError(f"unknown target {name!r}{hint}; known targets: "
                              f"{', '.join(PROFILES)}, float")
    return PROFILES[name]
