"""`snncompile check`: a compiled graph on a backend against the torch policy it came from.

Open loop on observations recorded in flight (actions, spikes per layer, with every spike flip
explained), then closed loop (the same seeded episodes flown by both). The backend is passed in
as functions, so this module depends on no backend.
"""

from __future__ import annotations

import numpy as np
import torch

from snncompile.errors import SnnCompileError
from snncompile.flight.evaluate import fly_episodes, summarize, torch_controller
from snncompile.training.policies.trace import record_layers

NEAR_THRESHOLD = 1e-5  # a flip is explained when the reference membrane is this close to thr
ACTION_TOLERANCE = 1e-5


def recorded_observations(model, count: int, seed: int, progress: bool = False) -> np.ndarray:
    """`count` observations seen while the torch policy flies (deterministic, nominal params)."""
    chunks, total, episode_seed = [], 0, seed
    while total < count:
        _, obs = fly_episodes(torch_controller(model), 200, seed=episode_seed, record_obs=count,
                              progress=progress)
        chunks.append(obs)
        total += obs.shape[0]
        episode_seed += 200
    return np.concatenate(chunks)[:count]


@torch.no_grad()
def torch_actions(model, obs: np.ndarray) -> np.ndarray:
    """Deterministic (mean) actions of the SB3 policy."""
    dist = model.policy.get_distribution(torch.as_tensor(obs, dtype=torch.float32))
    return dist.distribution.mean.numpy().astype(np.float64)


def _first_flips(flips: list[np.ndarray]):
    """Per observation, the first flip in causal order (cycle, then layer), or None."""
    cycles, batch = flips[0].shape[:2]
    firsts = {}
    for c in range(cycles):
        for layer, f in enumerate(flips):
            for b, n in zip(*np.nonzero(f[c])):
                firsts.setdefault(int(b), (c, layer, int(n)))
    return firsts


def spike_agreement(ref_spikes, ref_mems, torch_spikes, threshold: float) -> dict:
    """Per-layer agreement; each observation's first flip must be a near-threshold case (later
    flips in the same observation are its consequences)."""
    flips = [(r != t.astype(np.uint8)) for r, t in zip(ref_spikes, torch_spikes)]
    firsts = _first_flips(flips)
    margins = [abs(float(ref_mems[layer][c, b, n]) - threshold)
               for b, (c, layer, n) in firsts.items()]
    explained = [b for (b, _), m in zip(firsts.items(), margins) if m < NEAR_THRESHOLD]
    return {
        "explained_observations": sorted(explained),
        "per_layer_agreement": [1.0 - float(f.mean()) for f in flips],
        "neuron_cycles": int(sum(f.size for f in flips)),
        "flipped_neuron_cycles": int(sum(f.sum() for f in flips)),
        "observations_with_flips": len(firsts),
        "first_flips_near_threshold": int(sum(m < NEAR_THRESHOLD for m in margins)),
        "max_first_flip_margin": max(margins, default=0.0),
    }


def open_loop(graph, model, run_backend, obs: np.ndarray) -> dict:
    """Action and spike comparison on recorded observations (actor graphs)."""
    if graph.output_node() != "action":
        raise SnnCompileError(f"check compares actor graphs; this graph outputs "
                              f"{graph.output_node()!r}")
    result = run_backend(graph, obs)
    ours, theirs = result.outputs, torch_actions(model, obs)
    raw = np.abs(ours - theirs).max(axis=1)
    # compared as the env applies them: clipped to [-1, 1] (a mean of 130 flies as 1)
    diff = np.abs(np.clip(ours, -1.0, 1.0) - np.clip(theirs, -1.0, 1.0)).max(axis=1)
    report = {"observations": int(obs.shape[0]), "max_action_diff": float(diff.max()),
              "max_unclipped_action_diff": float(raw.max()),
              "actions_within_1e-5": float((diff <= ACTION_TOLERANCE).mean())}
    explained: set = set()
    lif_nodes = graph.neuron_nodes()
    if lif_nodes:
        spikes, _ = record_layers(model.policy.mlp_extractor, obs)
        threshold = float(graph.op(lif_nodes[0]).threshold)
        report["spikes"] = spike_agreement([result.spikes[n] for n in lif_nodes],
                                           [result.membranes[n] for n in lif_nodes], spikes,
                                           threshold)
        explained = set(report["spikes"].pop("explained_observations"))
    off = np.flatnonzero(diff > ACTION_TOLERANCE)
    report["unexplained_action_mismatches"] = int(sum(int(b) not in explained for b in off))
    return report


CLOSED_LOOP_TOLERANCE = {"crash_rate_diff_points": 1.0, "mean_reward_rel_diff": 0.01}


def verdict(report: dict) -> list[str]:
    """PASS/FAIL lines against the stated tolerances: every action (clipped to [-1, 1], as the
    env applies it) within 1e-5 of torch unless its difference follows a spike flip within 1e-5
    of threshold; in closed loop, crash rates
    within 1 point and mean rewards within 1 %."""
    ol = report["open_loop"]
    lines = [("PASS" if ol["unexplained_action_mismatches"] == 0 else "FAIL")
             + f": open loop, {ol['unexplained_action_mismatches']} of {ol['observations']} "
             f"actions off by more than {ACTION_TOLERANCE:g} without a near-threshold flip"]
    cl = report.get("closed_loop")
    if cl:
        ok = abs(cl["crash_rate_diff_points"]) <= CLOSED_LOOP_TOLERANCE["crash_rate_diff_points"] \
            and cl["mean_reward_rel_diff"] <= CLOSED_LOOP_TOLERANCE["mean_reward_rel_diff"]
        lines.append(("PASS" if ok else "FAIL") + f": closed loop, crash rate diff "
                     f"{cl['crash_rate_diff_points']:+.2f} points (<= 1), mean reward rel diff "
                     f"{100 * cl['mean_reward_rel_diff']:.2f} % (<= 1 %)")
    return lines


def closed_loop(model, backend_controller, episodes: int, seed: int,
                progress: bool = False) -> dict:
    """Table 1 metrics of torch and backend over the same seeded episodes, and differences."""
    torch_table = summarize(fly_episodes(torch_controller(model), episodes, seed=seed,
                                         progress=progress)[0])
    backend_table = summarize(fly_episodes(backend_controller, episodes, seed=seed,
                                           progress=progress)[0])
    rel = abs(backend_table["mean_reward"] - torch_table["mean_reward"])
    rel /= max(abs(torch_table["mean_reward"]), 1e-9)
    return {"episodes": episodes, "torch": torch_table, "backend": backend_table,
            "crash_rate_diff_points": backend_table["crash_rate"] - torch_table["crash_rate"],
            "mean_reward_rel_diff": rel}
