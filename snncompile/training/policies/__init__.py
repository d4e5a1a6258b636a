"""Actor-critic policies for SB3: the paper's spiking networks and the ANN baseline."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path


def load_ppo(path: str | Path, env=None, algorithm=None):
    """PPO.load with the policy class resolved by snncompile, not by the module path pickled in
    the zip (the policies moved from snncompile.policies to snncompile.training.policies).

    Trusted files only: SB3 unpickles the rest of the zip. `algorithm`: PPO or a subclass
    (energy-aware training); stateful policies load into sb3-contrib's RecurrentPPO."""
    from stable_baselines3 import PPO

    with zipfile.ZipFile(path) as zf:
        kwargs = json.loads(zf.read("data")).get("policy_kwargs", {})
    if kwargs.get("stateful"):
        from sb3_contrib import RecurrentPPO

        from snncompile.training.policies.stateful import StatefulSpikingPolicy as policy
        algorithm = RecurrentPPO
    elif "cycles" in kwargs:
        from snncompile.training.policies.spiking import SpikingActorCriticPolicy as policy
    else:
        from snncompile.training.policies.ann import AnnActorCriticPolicy as policy
    return (algorithm or PPO).load(path, env=env, device="cpu",
                                   custom_objects={"policy_class": policy})
