"""The paper's ANN baseline: separate 3 x 64 ReLU actor and critic (SB3 MlpPolicy settings).

A named subclass rather than MlpPolicy with activation_fn=nn.ReLU so that the saved policy_kwargs
are plain JSON values (a class object would be pickled into the zip)."""

from __future__ import annotations

from stable_baselines3.common.policies import ActorCriticPolicy
from torch import nn

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


class AnnActorCriticPolicy(ActorCriticPolicy):
    """Separate actor and critic MLPs with the given hidden sizes and activation name."""

    def __init__(self, *args, hidden: tuple | list = (64, 64, 64), activation: str = "relu",
                 **kwargs):
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        self.hidden, self.activation = tuple(int(h) for h in hidden), activation
        kwargs.setdefault("net_arch", dict(pi=list(self.hidden), vf=list(self.hidden)))
        kwargs["activation_fn"] = ACTIVATIONS[activation]
        super().__init__(*args, **kwargs)
