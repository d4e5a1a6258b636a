"""A stateful spiking actor for sb3-contrib's RecurrentPPO: membranes carry across control steps.

The actor is Linear -> snnTorch Leaky layers run C cycles per control step (C = 1: one timestep
per step, as Stroobants et al. 2022 fly a Crazyflie); its membranes are *not* zeroed between
steps, only when an episode starts. What feeds SB3's linear action head is, with readout
"rate", the last layer's spike rate over the C cycles (the lowered graph is the paper's spiking
MLP run as a stream), or with readout "li" a leaky integrator of the last layer's spikes,
carried across steps like the membranes: r = b r + (1 - b) s every cycle (NIR's LI with r = 1,
tau = dt / (1 - b), forward Euler). Why "li": at C = 1 a rate is binary, so the action's mean
jumps by whole head columns from step to step, and PPO's ratio of new to old probability leaves
its clip range on most samples (clip fraction 0.25 to 0.8 on the quadcopter); the integrator
makes the action a smooth function of the spike history (clip fraction under 0.1).

RecurrentPPO trains it by backpropagation through time over the rollout's sequences: it keeps
an LSTM's (h, c) state per env and step, and resets it where episodes start. SpikingRecurrentCore
takes the LSTM's place with the same call signature; h holds the membranes of each layer, c
the spikes of each layer's last cycle (carried for inspection; the subtract reset is computed
from the membrane, as snnTorch's Leaky computes it). The critic, used in training only, is
feedforward on the observation (enable_critic_lstm=False): a linear layer, then a tanh MLP.
"""

from __future__ import annotations

import torch
from sb3_contrib.common.recurrent.policies import RecurrentActorCriticPolicy
from torch import nn

CRITIC_HIDDEN = [64, 64]
IMPLEMENTATIONS = ("snntorch", "fused")
READOUTS = ("rate", "li")


class SpikingRecurrentCore(nn.Module):
    """nn.LSTM's interface over a spiking stack: forward(x (T, N, in), (h, c)) -> (spike rates
    (T, N, H), (h, c)); h, c: (layers, N, H), membranes and last spikes of each layer.

    Per control step, `cycles` times, for each layer l: m_l = beta m_l + W_l s_{l-1} + b_l -
    thr H(m_l[previous] - thr) (snnTorch Leaky, subtract reset with its one-cycle delay), s_l =
    H(m_l - thr); the output is layer L's spike count over the cycles / cycles (readout
    "rate"), or r = b r + (1 - b) s_L after every cycle (readout "li", b = readout_beta; r is
    carried in one more state slot, h[L], with c[L] kept zero)."""

    def __init__(self, input_size: int, hidden: tuple, cycles: int, beta: float,
                 threshold: float, implementation: str = "snntorch", readout: str = "rate",
                 readout_beta: float = 0.8):
        super().__init__()
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(f"implementation must be one of {IMPLEMENTATIONS}, "
                             f"got {implementation!r}")
        if readout not in READOUTS:
            raise ValueError(f"readout must be one of {READOUTS}, got {readout!r}")
        if not 0.0 <= readout_beta < 1.0:
            raise ValueError(f"readout_beta must be in [0, 1), got {readout_beta}")
        self.readout, self.readout_beta = readout, float(readout_beta)
        # "snntorch": the loop below (Leaky's step, held to snnTorch by the tests); "fused":
        # the numba kernels of fused_stateful.py (the same numbers, several times faster)
        self.implementation = implementation
        if len(set(hidden)) != 1:
            raise ValueError(f"a stateful stack needs layers of one width, got {hidden}")
        self.input_size, self.hidden, self.cycles = input_size, tuple(hidden), cycles
        # as RecurrentPPO reads them (its state shape); an LI readout keeps one more slot
        self.num_layers = len(hidden) + (readout == "li")
        self.hidden_size = hidden[-1]
        sizes = (input_size, *hidden)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.beta, self.threshold = float(beta), float(threshold)

    def forward(self, x: torch.Tensor, state: tuple, starts: torch.Tensor | None = None,
                record: list | None = None) -> tuple:
        """`starts` (T, N): 1 where an episode starts, the state zeroed before that step;
        `record`: a list that receives (spikes, membranes) of every layer at every cycle."""
        layers = len(self.layers)
        if self.implementation == "fused" and record is None and layers > 1 and \
                (self.readout == "rate" or self.cycles == 1):
            rates, (mem, spk) = self._fused(x, (state[0][:layers], state[1][:layers]), starts)
            if self.readout == "rate":
                return rates, (mem, spk)
            outputs, last = self._integrate(rates, state[0][layers], starts)
            return outputs, (torch.cat([mem, last[None]]), torch.cat([spk, state[1][layers:]]))
        mems, spikes = list(state[0].unbind(0)), list(state[1].unbind(0))
        first = self.layers[0](x)  # layer 1's currents for the whole sequence in one product
        keep = None if starts is None else (1.0 - starts).unsqueeze(-1)
        resets = set() if starts is None else set(torch.nonzero(starts.any(1)).flatten().tolist())
        rates = []
        for t, current in enumerate(first):
            if t in resets:
                mems = [m * keep[t] for m in mems]
                spikes = [s * keep[t] for s in spikes]
            count = 0.0
            for _ in range(self.cycles):
                for i, layer in enumerate(self.layers):
                    drive = current if i == 0 else layer(spikes[i - 1])
                    spikes[i], mems[i] = self._leaky_step(drive, mems[i], spikes[i])
                if self.readout == "li":  # the integrator's slot follows the layers'
                    mems[layers] = self._li_step(mems[layers], spikes[layers - 1])
                if record is not None:
                    record.append(([sp.detach() for sp in spikes], [m.detach() for m in mems]))
                count = count + spikes[layers - 1]
            rates.append(mems[layers] if self.readout == "li" else count / self.cycles)
        return torch.stack(rates), (torch.stack(mems), torch.stack(spikes))

    def _li_step(self, r: torch.Tensor, spike: torch.Tensor) -> torch.Tensor:
        """The LI readout's cycle: r = b r + (1 - b) s (b = readout_beta)."""
        return self.readout_beta * r + (1.0 - self.readout_beta) * spike

    def _integrate(self, spikes: torch.Tensor, r: torch.Tensor, starts) -> tuple:
        """The LI readout over a sequence of the last layer's spikes (T, N, H) at C = 1, from r
        (N, H), zeroed where an episode starts: (r at every step, r after the last)."""
        outputs = []
        for t, spike in enumerate(spikes):
            if starts is not None:
                r = r * (1.0 - starts[t]).unsqueeze(-1)
            r = self._li_step(r, spike)
            outputs.append(r)
        return torch.stack(outputs), r

    def _fused(self, x: torch.Tensor, state: tuple, starts: torch.Tensor | None) -> tuple:
        """forward() on the numba kernels (fused_stateful.py): the same numbers, up to a spike
        flip where BLAS rounds a current an ulp apart."""
        from snncompile.training.policies.fused_stateful import FusedStatefulStack

        keep = torch.ones(x.shape[:2]) if starts is None else 1.0 - starts
        weights = torch.stack([layer.weight for layer in self.layers[1:]])
        biases = torch.stack([layer.bias for layer in self.layers[1:]])
        rates, mem, spk = FusedStatefulStack.apply(self.layers[0](x), weights, biases, state[0],
                                                   state[1], keep, self.cycles, self.beta,
                                                   self.threshold)
        return rates, (mem, spk)

    def _leaky_step(self, current: torch.Tensor, mem: torch.Tensor, spike: torch.Tensor) -> tuple:
        """snntorch.Leaky's step: subtract reset by H(previous membrane - thr), detached (the
        previous spike, which is that), strict threshold, atan surrogate (alpha 2);
        tests/test_stateful.py holds it to Leaky itself."""
        mem = self.beta * mem + current - spike.detach() * self.threshold
        return _AtanSpike.apply(mem - self.threshold), mem


class _AtanSpike(torch.autograd.Function):
    """H(u) forward (strict), snnTorch's atan surrogate backward: 1 / (1 + (pi u)^2) (alpha 2)."""

    @staticmethod
    def forward(ctx, u):
        ctx.save_for_backward(u)
        return (u > 0).to(u.dtype)

    @staticmethod
    def backward(ctx, grad):
        (u,) = ctx.saved_tensors
        return grad / (1 + (torch.pi * u) ** 2)


class StatefulSpikingPolicy(RecurrentActorCriticPolicy):
    """RecurrentActorCriticPolicy whose recurrent actor is SpikingRecurrentCore; the critic
    (training only) is sb3-contrib's: a linear layer of the observation, then a tanh MLP."""

    def __init__(self, *args, cycles: int = 1, beta: float = 0.9, threshold: float = 1.0,
                 hidden: tuple | list = (64, 64), stateful: bool = True,
                 implementation: str = "fused", readout: str = "rate",
                 readout_beta: float = 0.8, **kwargs):
        hidden = tuple(int(h) for h in hidden)
        self.spiking = dict(cycles=int(cycles), beta=float(beta), threshold=float(threshold),
                            hidden=hidden, readout=readout, readout_beta=float(readout_beta))
        slots = len(hidden) + (readout == "li")  # the LI readout's state rides in one more slot
        kwargs.update(lstm_hidden_size=hidden[-1], n_lstm_layers=slots, shared_lstm=False,
                      enable_critic_lstm=False, net_arch=dict(pi=[], vf=CRITIC_HIDDEN))
        super().__init__(*args, **kwargs)
        self.lstm_actor = SpikingRecurrentCore(self.features_dim, **self.spiking,
                                               implementation=implementation)
        # the parent built its optimizer over the LSTM it made: rebuild it over the spiking core
        self.optimizer = self.optimizer_class(self.parameters(), lr=self.optimizer.defaults["lr"],
                                              **self.optimizer_kwargs)

    @staticmethod
    def _process_sequence(features, lstm_states, episode_starts, lstm) -> tuple:
        """RecurrentActorCriticPolicy._process_sequence's batching, with the episode resets done
        inside the spiking core (one call per sequence, not one per timestep)."""
        n_seq = lstm_states[0].shape[1]
        sequence = features.reshape((n_seq, -1, lstm.input_size)).swapaxes(0, 1)
        starts = episode_starts.reshape((n_seq, -1)).swapaxes(0, 1)
        output, states = lstm(sequence, lstm_states, starts)
        return torch.flatten(output.transpose(0, 1), start_dim=0, end_dim=1), states
