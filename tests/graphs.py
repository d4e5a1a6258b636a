"""Small seeded graphs built in code, and the hover command, shared by the tests."""

import math

import numpy as np

from snncompile.lower.builders import policy_attrs, spiking_mlp
from snncompile.quad.params import GRAVITY, NOMINAL


def small_snn(seed=0, cycles=5, n_in=6, hidden=8, n_out=3, reset="subtract", timing="delayed"):
    rng = np.random.default_rng(seed)
    sizes = [n_in, hidden, hidden]
    layers = [(rng.normal(0, 0.8, (b, a)).astype(np.float32), rng.normal(0.3, 0.2, b)
               .astype(np.float32)) for a, b in zip(sizes, sizes[1:])]
    head = (rng.normal(0, 0.5, (n_out, hidden)).astype(np.float32), np.zeros(n_out, np.float32))
    lif = dict(beta=0.95, threshold=1.0, reset=reset, reset_timing=timing)
    attrs = policy_attrs(cycles, n_in, n_out, {"kind": "snn", "network": "actor", "file": "t"})
    return spiking_mlp(layers, head, lif, attrs, "action")


def random_snn(seed: int, cuba: bool, recurrent: bool):
    """A seeded random float graph: 5 -> 12 -> 10 -> 3, CubaLIF or LIF, optional recurrence."""
    from snncompile.ir import ops
    from snncompile.ir.graph import Graph

    rng = np.random.default_rng(seed)
    sizes = [5, 12, 10]
    graph = Graph(policy_attrs(8, 5, 3, {"kind": "snn", "network": "actor", "file": "r"}))
    prev = graph.add("obs", ops.Input(5))
    for i, (a, b) in enumerate(zip(sizes, sizes[1:]), start=1):
        prev = graph.add(f"fc{i}", ops.Dense(rng.normal(0, 0.8, (b, a)), rng.normal(0.3, 0.2, b)),
                         prev)
        neuron = ops.CubaLIF(b, 0.7, 0.9, 1.0) if cuba else ops.LIF(b, 0.9, 1.0)
        prev = graph.add(f"lif{i}", neuron, prev)
    if recurrent:
        graph.add("rec2", ops.Dense(rng.normal(0, 0.3, (10, 10)), np.zeros(10)), [("lif2", 1)])
        graph.connect("rec2", "lif2")
    graph.add("rate", ops.RateReadout(10), "lif2")
    graph.add("head", ops.Dense(rng.normal(0, 0.5, (3, 10)), np.zeros(3)), "rate")
    graph.add("action", ops.Output(3), "head")
    return graph


HOVER_W = math.sqrt(GRAVITY / (4 * NOMINAL.k_w))


def steady_command(w: float) -> float:
    """U whose steady-state motor speed is w (inverse of eq. 5)."""
    y = ((w - NOMINAL.w_min) / (NOMINAL.w_max - NOMINAL.w_min)) ** 2
    k = NOMINAL.k_l
    return (-(1 - k) + math.sqrt((1 - k) ** 2 + 4 * k * y)) / (2 * k)


def hover_command() -> float:
    """U that holds the motors at the hover speed."""
    return steady_command(HOVER_W)


TARGET_CHOICES = (("loihi1", {"reset": "zero"}), ("loihi2", {}), ("cortex-m7", {}))


def _random_neurons(kind: str, rng, size: int, beta: float, threshold: float, reset: str):
    """A float op of the registered neuron kind `kind` (snncompile.ir.neurons.KINDS) with the
    drawn membrane, threshold and reset (and, for its own fields, further draws)."""
    from snncompile.ir import ops
    from snncompile.ir.neurons import FloorLIF, MultiSpikeLIF

    builders = {
        "lif": lambda: ops.LIF(size, beta, threshold, reset),
        "cuba-lif": lambda: ops.CubaLIF(size, float(rng.uniform(0.3, 0.95)), beta, threshold,
                                        reset),
        "floor-lif": lambda: FloorLIF(size, beta, threshold, reset),
        "multispike-lif": lambda: MultiSpikeLIF(size, beta, threshold,
                                                -threshold if rng.random() < 0.5 else None),
    }
    return builders[kind]()


def _draw_kind(rng, kinds: list[str]) -> str:
    """One of `kinds` from one uniform draw: cuba-lif below 0.4 where it is among them, the
    others evenly over the rest (for lif and cuba-lif alone, the draw the seeds had before
    more kinds were registered: the same seeds stay the same graphs)."""
    r, rest = rng.random(), [k for k in kinds if k != "cuba-lif"]
    if "cuba-lif" in kinds:
        if r < 0.4 or not rest:
            return "cuba-lif"
        r = (r - 0.4) / 0.6
    return rest[min(len(rest) - 1, int(r * len(rest)))]


def one_bit_kinds(target: str) -> list[str]:
    """The registered kinds of one-bit spikes that `target` runs: random_float_case's draw
    (a kind firing counts is drawn by random_conv_case: the chip kernel runs one-bit kinds)."""
    from snncompile.integer.targets import get_profile
    from snncompile.ir.neurons import KINDS

    return [name for name, kind in KINDS.items()
            if not kind.spike_counts and get_profile(target).runs(name)]


def _random_weights(rng, rows: int, cols: int) -> np.ndarray:
    """Weights of one layer: a magnitude drawn log-uniformly from 1e-3 to 1e3, random signs,
    and a few outliers 100 times larger (weights that set a per-layer scale on their own)."""
    magnitude = 10.0 ** rng.uniform(-3, 3)
    weight = rng.normal(0, magnitude / np.sqrt(cols), (rows, cols))
    outliers = rng.random((rows, cols)) < 0.02
    weight[outliers] *= 100.0
    weight[np.abs(weight).max(axis=1) == 0, 0] = magnitude  # no all-zero output channel
    return weight


def random_float_case(seed: int, kinds: tuple | None = None, shapes: bool = True):
    """(float graph, target, allow_approx, calibration observations) of a seeded random spiking
    network, drawn from the ranges of issue 18: 1-3 layers of 1-257 neurons, each of a
    registered one-bit neuron kind the target runs (lif, cuba-lif, floor-lif: one_bit_kinds),
    subtract or zero reset, a recurrent input over a delay of 1-3 on some layers, weights from
    1e-3 to 1e3 with outliers, 1-64 cycles; and a target among loihi1, loihi2, spinnaker2 and
    cortex-m7. `kinds`: only these kinds (a consumer that runs some, as Lava runs lif and
    cuba-lif). `shapes`: also the other shapes a layer takes, from a draw of their own (so that
    the first draw's graphs stay those the seeds always were): a feed-forward input over a
    delay of 1-2 cycles, a second feed-forward input skipping a layer, and spinnaker2 (16-bit
    weights) in place of some loihi2 graphs."""
    from snncompile.ir import ops
    from snncompile.ir.graph import Graph

    rng = np.random.default_rng(seed)
    n_layers, cycles, n_in = int(rng.integers(1, 4)), int(rng.integers(1, 65)), \
        int(rng.integers(1, 9))
    sizes = [n_in] + [int(rng.choice([1, 2, 3, 7, 8, 9, 31, 64, 65, 100, 257]))
                      for _ in range(n_layers)]
    target, allow = TARGET_CHOICES[int(rng.integers(len(TARGET_CHOICES)))]
    shape_rng = np.random.default_rng([seed, 1])
    if shapes and target == "loihi2" and shape_rng.random() < 0.4:
        target = "spinnaker2"
    n_out = int(rng.integers(1, 5))
    graph = Graph(policy_attrs(cycles, n_in, n_out, {"kind": "snn", "network": "actor",
                                                     "file": f"random-{seed}"}))
    prev = graph.add("obs", ops.Input(n_in))
    for k, (a, b) in enumerate(zip(sizes, sizes[1:]), start=1):
        weight = _random_weights(rng, b, a)
        scale = float(np.median(np.abs(weight)) * np.sqrt(a))  # a typical input current
        bias = rng.normal(0.2, 0.3, b) * scale
        late = int(shape_rng.integers(1, 3)) if shapes and k > 1 and \
            shape_rng.random() < 0.25 else 0
        prev = graph.add(f"fc{k}", ops.Dense(weight, bias), [(prev, late)])
        reset = str(rng.choice(["subtract", "zero"]))
        # thresholds from a tenth to ten times the typical current: 8-bit weights cannot
        # express a threshold below their own step, and the quantizer refuses those
        beta, threshold = float(rng.uniform(0.5, 1.0)), float(scale * 10.0 ** rng.uniform(-1, 1))
        drawn = [k for k in one_bit_kinds(target) if kinds is None or k in kinds]
        neuron = _random_neurons(_draw_kind(rng, drawn), rng, b, beta, threshold, reset)
        layer = graph.add(f"lif{k}", neuron, prev)
        if rng.random() < 0.4:
            delay = int(rng.integers(1, 4))
            graph.add(f"rec{k}", ops.Dense(_random_weights(rng, b, b), np.zeros(b)),
                      [(layer, delay)])
            graph.connect(f"rec{k}", layer)
        if shapes and k > 2 and shape_rng.random() < 0.4:  # layer k - 2 feeds layer k too
            graph.add(f"skip{k}", ops.Dense(_random_weights(shape_rng, b, sizes[k - 2]),
                                            np.zeros(b)), f"lif{k - 2}")
            graph.connect(f"skip{k}", layer)
        prev = layer
    graph.add("rate", ops.RateReadout(sizes[-1]), prev)
    graph.add("head", ops.Dense(_random_weights(rng, n_out, sizes[-1]), rng.normal(0, 1, n_out)),
              "rate")
    graph.add("action", ops.Output(n_out), "head")
    calibration = rng.normal(0, 1, (64, n_in)) * rng.uniform(0.5, 3, n_in)
    return graph, target, allow, calibration


def extreme_observations(calibration: np.ndarray, seed: int) -> np.ndarray:
    """Observations up to 1e8 times the calibration range, and rows with +-inf and NaN."""
    rng = np.random.default_rng(seed)
    n_in = calibration.shape[1]
    span = np.abs(calibration).max(axis=0)
    factors = 10.0 ** rng.uniform(-1, 8, (24, 1))
    wide = rng.uniform(-1, 1, (24, n_in)) * span * factors
    special = rng.uniform(-1, 1, (8, n_in)) * span
    for row, value in zip(special, (np.inf, -np.inf, np.nan, np.inf, -np.inf, np.nan, np.nan,
                                    np.inf)):
        row[rng.integers(n_in)] = value
    special[-1, :] = np.inf
    return np.concatenate([calibration[:8], wide, special])


def random_conv_case(seed: int, multi_spike: bool = True):
    """(float graph, calibration) of a seeded random convolutional spiking network for
    cortex-m7 (issue 30): event counts in (1-3 channels, 3-12 rows and columns), 1-2 Conv2d
    (kernels 1-5, stride 1-2, padding 0-2, dilation 1-2, groups 1 or depthwise) each into
    LIF or (`multi_spike`) multi-spike neurons (reset by subtraction), a SumPool2d after some,
    then Flatten, a Dense into 1-4 neurons and their rate readout, held over 1-6 cycles."""
    from snncompile.ir import ops
    from snncompile.ir.graph import Graph
    from snncompile.ir.neurons import MultiSpikeLIF

    rng = np.random.default_rng(10_000 + seed)
    shape = (int(rng.integers(1, 4)), int(rng.integers(3, 13)), int(rng.integers(3, 13)))
    cycles, n_out = int(rng.integers(1, 7)), int(rng.integers(1, 5))
    graph = Graph(policy_attrs(cycles, int(np.prod(shape)), n_out, {
        "kind": "snn", "network": "actor", "file": f"random-conv-{seed}"}))
    prev = graph.add("events", ops.Input(int(np.prod(shape))))

    def neurons(size: int, current: float):
        threshold = current * float(10.0 ** rng.uniform(-0.5, 0.5))
        if rng.random() < 0.5 and multi_spike:
            return MultiSpikeLIF(size, float(rng.uniform(0.6, 1.0)), threshold,
                                 -threshold if rng.random() < 0.5 else None)
        return ops.LIF(size, float(rng.uniform(0.6, 1.0)), threshold, "subtract")

    for k in range(1, int(rng.integers(1, 3)) + 1):
        op = _random_conv(rng, shape)
        if op is None:
            break
        prev = graph.add(f"conv{k}", op, prev)
        current = float(np.abs(op.weight).sum(axis=(1, 2, 3)).mean()) * 0.15
        prev = graph.add(f"n{k}", neurons(op.size, current), prev)
        shape = op.out_shape
        if rng.random() < 0.5 and min(shape[1:]) >= 2:
            pool = ops.SumPool2d(shape, (2, 2), (2, 2))
            prev = graph.add(f"pool{k}", pool, prev)
            shape = pool.out_shape
    size = int(np.prod(shape))
    prev = graph.add("flat", ops.Flatten(size), prev)
    weight = _random_weights(rng, n_out, size)
    prev = graph.add("fc", ops.Dense(weight, np.zeros(n_out)), prev)
    prev = graph.add("out", neurons(n_out, float(np.abs(weight).sum(axis=1).mean()) * 0.05), prev)
    graph.add("rate", ops.RateReadout(n_out), prev)
    graph.add("action", ops.Output(n_out), "rate")
    calibration = rng.integers(0, 3, (32, int(np.prod(graph.op("events").size)))).astype(float)
    return graph, calibration


def _random_conv(rng, shape):
    """A Conv2d on (channels, rows, columns) with random geometry, or None if none fits."""
    from snncompile.ir import ops

    channels = shape[0]
    groups = channels if channels > 1 and rng.random() < 0.3 else 1
    out = groups * int(rng.integers(1, 3)) if groups > 1 else int(rng.integers(1, 5))
    kernel = (int(rng.integers(1, 6)), int(rng.integers(1, 6)))
    stride, padding = (int(rng.integers(1, 3)),) * 2, (int(rng.integers(0, 3)),) * 2
    dilation = (int(rng.integers(1, 3)),) * 2
    for k in range(2):  # the kernel's span must fit the padded input
        while dilation[k] * (kernel[k] - 1) + 1 > shape[k + 1] + 2 * padding[k] and kernel[k] > 1:
            kernel = tuple(kernel[j] - (j == k) for j in range(2))
    weight = _random_weights(rng, out, channels // groups * kernel[0] * kernel[1])
    weight = weight.reshape(out, channels // groups, *kernel)
    try:
        return ops.Conv2d(shape, weight, rng.normal(0, 0.1, out) * np.abs(weight).max(),
                          stride, padding, dilation, groups)
    except Exception:
        return None


def extreme_events(calibration: np.ndarray, seed: int) -> np.ndarray:
    """Event counts up to 1e6 (beyond the 16-bit event input: saturated), and rows with +-inf
    and NaN, after the first calibration rows."""
    rng = np.random.default_rng(seed)
    n_in = calibration.shape[1]
    wide = np.floor(10.0 ** rng.uniform(0, 6, (8, 1)) * rng.random((8, n_in)))
    special = np.floor(rng.random((4, n_in)) * 3)
    for row, value in zip(special, (np.inf, -np.inf, np.nan, np.inf)):
        row[rng.integers(n_in)] = value
    return np.concatenate([calibration[:8], wide, special])
