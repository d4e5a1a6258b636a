"""Quantization-aware evaluation: what compiling a policy for each target costs in flight, after
training (post-training quantization, the target's reset approximated where it lacks the
policy's: loihi1's reset to zero) and for a policy trained for that target (`train --target`,
compiled with no approximation), side by side on the same seeded episodes.

Loss = the float policy's mean reward - the compiled graph's, with the standard error of the
difference of two independent means (sqrt(se_a^2 + se_b^2); the episodes share seeds, so this
is conservative). A target-trained policy flies in the timing it was trained in: aligned on
numpy-int, or the chip model's hardware timing (train --timing hardware); the post-training
graph of that target then flies in the same timing, so the two compare like with like.
"""

from __future__ import annotations

import math
from pathlib import Path

from snncompile.errors import SnnCompileError

KEYS = ("mean_reward", "sem_reward", "crash_rate", "crash_rate_se")
CALIBRATION_EPISODES = 50  # as compile and simulate calibrate


def _summary(controller, episodes: int, seed: int, task, progress: bool) -> dict:
    from snncompile.flight.evaluate import fly_episodes, summarize

    table = summarize(fly_episodes(controller, episodes, seed=seed, task=task,
                                   progress=progress)[0])
    return {k: table[k] for k in KEYS}


def _with_loss(flight: dict, reference: dict) -> dict:
    loss = reference["mean_reward"] - flight["mean_reward"]
    se = math.hypot(reference["sem_reward"], flight["sem_reward"])
    return dict(flight, loss=loss, loss_se=se)


def _compiled(graph, target: str, task, approx: dict | None):
    from snncompile.backends import numpy_ref
    from snncompile.flight.evaluate import calibration_observations
    from snncompile.pipeline import compile_graph

    obs = calibration_observations(numpy_ref.make_controller(graph), CALIBRATION_EPISODES,
                                   task=task)
    return compile_graph(graph, target, obs, approx)[0]


def _controller(int_graph, timing: dict | None):
    """numpy-int (aligned), or the chip model in the hardware timing trained for."""
    from snncompile.backends import numpy_ref

    if timing is None:
        return numpy_ref.make_int_controller(int_graph), "numpy-int"
    from snncompile.backends.loihi import make_controller

    return make_controller(int_graph, "hardware", timing["window"]), \
        f"loihi (hardware, {timing['window']})"


def trained_targets(paths: list) -> dict:
    """{target: (policy path, its float graph)} of target-trained policy zips, each read from
    the target its graph records (train --target); one that records none is refused."""
    from snncompile.pipeline import load_graph

    found = {}
    for path in paths:
        graph = load_graph(path)
        target = (graph.attrs.get("source") or {}).get("trained_for")
        if target is None:
            raise SnnCompileError(f"--trained {path}: not trained for a target (train "
                                  "--target); give a policy that was")
        if target in found:
            raise SnnCompileError(f"--trained {path}: a second policy trained for {target}")
        found[target] = (Path(path), graph)
    return found


def target_losses(graph, targets: list, trained: dict, episodes: int, seed: int, task,
                  progress: bool = False) -> dict:
    """{"float": flight, target: {"backend", "post_training": flight + loss, "target_trained":
    flight + loss (where `trained` has one)}} for the float `graph` (trained: as
    trained_targets returns it)."""
    from snncompile.backends import numpy_ref
    from snncompile.integer.targets import reset_approximation

    reference = _summary(numpy_ref.make_float32_controller(graph), episodes, seed, task,
                         progress)
    result = {"float": reference, "episodes": episodes, "seed": seed}
    for target in targets:
        approx = reset_approximation(target)
        own = trained.get(target)
        timing = (own[1].attrs.get("source") or {}).get("trained_timing") if own else None
        controller, backend = _controller(_compiled(graph, target, task, approx), timing)
        row = {"backend": backend, "post_training": _with_loss(
            _summary(controller, episodes, seed, task, progress), reference)}
        if own is not None:
            controller, _ = _controller(_compiled(own[1], target, task, None), timing)
            row["target_trained"] = dict(_with_loss(
                _summary(controller, episodes, seed, task, progress), reference),
                policy=str(own[0]))
        result[target] = row
    return result


def format_losses(result: dict, targets: list) -> list[str]:
    """The side-by-side table as text lines."""
    ref = result["float"]
    lines = [f"quantization loss ({result['episodes']} episodes, seed {result['seed']}; float "
             f"{ref['mean_reward']:.2f} +- {ref['sem_reward']:.2f}, {ref['crash_rate']:.1f} % "
             "crashes):"]
    cell = lambda f: f"{f['mean_reward']:.2f} (loss {f['loss']:+.2f} +- {f['loss_se']:.2f}, "\
        f"{f['crash_rate']:.1f} % crashes)"  # noqa: E731
    for target in targets:
        row = result[target]
        trained = cell(row["target_trained"]) if "target_trained" in row else \
            "no target-trained policy (--trained)"
        lines.append(f"  {target:<10} {row['backend']}: post-training {cell(row['post_training'])}"
                     f"; target-trained {trained}")
    return lines
