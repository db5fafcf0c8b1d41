"""Actor and Monte-Carlo-dropout critic (the paper: actor 2 x 100; critic 100-100-50 with
dropout before each layer).

The forward passes call the functional ops directly on the layers' parameters rather than
through nn.Sequential: with networks this small, the module-call machinery costs more than the
arithmetic (it was a quarter of a training run's time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


def _linear_stack(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.ModuleList:
    sizes = [in_dim, *hidden, out_dim]
    return nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True))


def _weights(layers: nn.ModuleList) -> list[tuple[nn.Parameter, nn.Parameter]]:
    """(weight, bias) per layer, gathered once: a module attribute lookup costs a microsecond,
    and the explicit passes make a few dozen per update. The Parameter objects stay the same
    when their data moves (flatten_parameters_) or is loaded, so the list stays current."""
    return [(layer.weight, layer.bias) for layer in layers]


def _numpy_weights(layers: nn.ModuleList) -> list[tuple[np.ndarray, np.ndarray]]:
    """numpy views of each layer's (weight, bias): they follow in-place updates and loads."""
    return [(layer.weight.detach().numpy(), layer.bias.detach().numpy()) for layer in layers]


def _numpy_relu_stack(weights: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
    """ReLU hidden layers, linear last layer (the output's activation is the caller's)."""
    for w, b in weights[:-1]:
        x = np.maximum(x @ w.T + b, 0.0)
    w, b = weights[-1]
    return x @ w.T + b


class Actor(nn.Module):
    """obs -> u in [-1, 1]: ReLU hidden layers, tanh output."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.layers = _linear_stack(obs_dim, hidden, act_dim)
        self._wb = _weights(self.layers)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs
        for layer in self.layers[:-1]:
            x = torch.relu(F.linear(x, layer.weight, layer.bias))
        last = self.layers[-1]
        return torch.tanh(F.linear(x, last.weight, last.bias))

    @torch.no_grad()
    def forward_tape(self, obs: torch.Tensor) -> tuple[torch.Tensor, Tape]:
        """forward() without autograd, keeping what `backward` needs (the same ops)."""
        x, tape = obs, Tape([], [], [])
        last = len(self._wb) - 1
        for k, (weight, bias) in enumerate(self._wb):
            tape.inputs.append(x)
            x = F.linear(x, weight, bias)
            x = torch.relu(x) if k < last else torch.tanh(x)
            tape.outputs.append(x)
            tape.masks.append(None)
        return x, tape

    def param_grads(self, tape: Tape, grad_u: torch.Tensor,
                    out: list[torch.Tensor] | None = None) -> list[torch.Tensor]:
        """Gradients of the parameters from the loss's gradient with respect to the output u
        (tanh's backward first: grad (1 - u^2), as autograd computes it); `out`: see
        `backward`."""
        grad = torch.ops.aten.tanh_backward(grad_u, tape.outputs[-1])
        return backward(self._wb, tape, grad, out=out)[0]

    def numpy_policy(self):
        """The same forward pass in numpy, on views of the live parameters (the optimiser
        updates them in place, so the views stay current). Acting one step at a time, torch's
        per-call overhead is ten times the arithmetic."""
        weights = _numpy_weights(self.layers)

        def act(obs: np.ndarray) -> np.ndarray:
            return np.tanh(_numpy_relu_stack(weights, np.asarray(obs, dtype=np.float32)))

        return act


class GaussianActor(nn.Module):
    """obs -> a tanh-squashed Gaussian over u in [-1, 1] (SAC's actor): ReLU hidden layers, the
    last layer's outputs the mean and the log standard deviation of the pre-tanh action z.
    u = tanh(z); the deterministic policy (evaluation) is tanh(mean)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int],
                 log_std_min: float, log_std_max: float):
        super().__init__()
        self.act_dim = int(act_dim)
        self.layers = _linear_stack(obs_dim, hidden, 2 * act_dim)
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, log_std) of z, log_std clamped to its range (an unbounded spread would let
        the entropy bonus push it without limit where Q is flat)."""
        x = obs
        for layer in self.layers[:-1]:
            x = torch.relu(F.linear(x, layer.weight, layer.bias))
        last = self.layers[-1]
        out = F.linear(x, last.weight, last.bias)
        mean, log_std = out[..., :self.act_dim], out[..., self.act_dim:]
        return mean, log_std.clamp(self.log_std_min, self.log_std_max)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A reparameterised draw u = tanh(mean + std * eps), eps from torch's generator; returns
        u, its log-density (n,) and the deterministic action tanh(mean). The density of the
        squash: log N(z) - sum log(1 - tanh(z)^2), the last written 2 (log 2 - z - softplus(-2z))
        so that it stays finite where tanh saturates."""
        mean, log_std = self(obs)
        std = log_std.exp()
        eps = torch.randn_like(mean)
        z = mean + std * eps
        log_normal = -0.5 * eps.pow(2) - log_std - 0.5 * math.log(2.0 * math.pi)
        log_squash = 2.0 * (math.log(2.0) - z - F.softplus(-2.0 * z))
        log_prob = (log_normal - log_squash).sum(-1)
        return torch.tanh(z), log_prob, torch.tanh(mean)

    def numpy_policy(self):
        """The deterministic policy tanh(mean) in numpy, on views of the live parameters (as
        `Actor.numpy_policy`)."""
        weights = _numpy_weights(self.layers)
        act_dim = self.act_dim

        def act(obs: np.ndarray) -> np.ndarray:
            out = _numpy_relu_stack(weights, np.asarray(obs, dtype=np.float32))
            return np.tanh(out[:, :act_dim])

        return act

    def numpy_sampler(self):
        """(obs, rng) -> a draw tanh(mean + std * eps), eps from the numpy generator `rng` (the
        training loop's exploration generator, so that acting never moves torch's)."""
        weights = _numpy_weights(self.layers)
        act_dim, low, high = self.act_dim, self.log_std_min, self.log_std_max

        def sample(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
            out = _numpy_relu_stack(weights, np.asarray(obs, dtype=np.float32))
            mean, log_std = out[:, :act_dim], np.clip(out[:, act_dim:], low, high)
            return np.tanh(mean + np.exp(log_std) * rng.standard_normal(mean.shape))

        return sample


def dropout_mask(x: torch.Tensor, p: float) -> torch.Tensor:
    """Inverted dropout's mask for `x` from uniform draws, built in place as floats (1/(1-p)
    where kept, 0 where dropped)."""
    keep = 1.0 - p
    return torch.rand_like(x).lt_(keep).mul_(1.0 / keep)


def mc_dropout(x: torch.Tensor, p: float) -> torch.Tensor:
    """Inverted dropout from uniform draws: nn.Dropout's maths, about twice as fast on a CPU
    (torch's bernoulli_ dominates a small critic's forward pass)."""
    return x * dropout_mask(x, p)


class Tape(NamedTuple):
    """What a forward pass keeps for `backward`, per layer: its input (after dropout), its
    output (after its activation) and the dropout mask applied to its input (or None)."""
    inputs: list[torch.Tensor]
    outputs: list[torch.Tensor]
    masks: list[torch.Tensor | None]


def backward(weights: list[tuple[torch.Tensor, torch.Tensor]], tape: Tape, grad: torch.Tensor, *,
             params: bool = True, input_grad: bool = False,
             out: list[torch.Tensor] | None = None) -> tuple[list[torch.Tensor],
                                                             torch.Tensor | None]:
    """Explicit backpropagation through a ReLU stack recorded in `tape`, from the gradient with
    respect to its last layer's pre-activation output (n, out).

    Returns the parameters' gradients (weight, bias per layer, in `parameters()` order; empty
    if not `params`) and the gradient with respect to the stack's input (if `input_grad`). Each
    op is the one torch's autograd runs for F.linear, relu and dropout (addmm's backward: grad^T
    x and grad W; relu's: threshold_backward), so the gradients are autograd's up to float32
    rounding: a matrix product's summation order is its BLAS kernel's choice, which differs
    between CPUs (equal to the bit on the Intel machines measured, the last bits apart on an AMD
    EPYC; tests/test_agent.py). Without the graph's bookkeeping an update is ~25 % faster: with
    networks this small the autograd engine costs about as much as the arithmetic.

    `out` (with `params`): a tensor per parameter (e.g. `Adam.grad_views`) that the gradients
    are written into, by the same kernels; the list `out` itself is returned."""
    grads: list[torch.Tensor] = []
    last = len(weights) - 1
    for k in range(last, -1, -1):
        if k < last:
            grad = torch.ops.aten.threshold_backward(grad, tape.outputs[k], 0)
        if params and out is not None:
            torch.sum(grad, 0, out=out[2 * k + 1])
            torch.mm(grad.t(), tape.inputs[k], out=out[2 * k])
        elif params:
            grads += [grad.sum(0), grad.t().mm(tape.inputs[k])]  # reversed below
        if k > 0 or input_grad:
            grad = grad.mm(weights[k][0])
            if tape.masks[k] is not None:
                grad = grad * tape.masks[k]
    if params and out is not None:
        return out, (grad if input_grad else None)  # the list itself (Adam.step reads it in place)
    return grads[::-1], (grad if input_grad else None)


class Critic(nn.Module):
    """(obs, u) -> Q, with dropout in front of every hidden layer.

    With dropout active (`set_dropout(True)`), repeated passes are samples of a Monte-Carlo-
    dropout approximation of the posterior over Q (Gal & Ghahramani, 2016); inactive, the pass
    is the deterministic (mean-weight) estimate.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int], dropout: float,
                 dropout_input: bool = True):
        super().__init__()
        self.layers = _linear_stack(obs_dim + act_dim, hidden, 1)
        self._wb = _weights(self.layers)
        self.dropout = float(dropout)
        # The paper puts dropout before every layer, the first included, which drops raw inputs
        # (the action, the SOC) at random; dropout_input=False keeps it on hidden units only.
        self.dropout_input = bool(dropout_input)
        self.dropout_active = True

    def set_dropout(self, active: bool) -> None:
        self.dropout_active = bool(active)

    def _dropped(self, k: int) -> bool:
        """Whether layer k's input gets dropout. The sites: in front of every hidden layer (the
        paper's; the first drops inputs), or, without input dropout, on the output of every
        hidden layer."""
        if not (self.dropout_active and self.dropout > 0):
            return False
        if self.dropout_input:
            return k < len(self.layers) - 1
        return k >= 1

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, action], dim=-1)
        for k, layer in enumerate(self.layers):
            if self._dropped(k):
                x = mc_dropout(x, self.dropout)
            x = F.linear(x, layer.weight, layer.bias)
            if k < len(self.layers) - 1:
                x = torch.relu(x)
        return x.squeeze(-1)

    @torch.no_grad()
    def forward_tape(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, Tape]:
        """forward() without autograd, keeping what `backward` needs: the same ops, and the
        same draws from torch's generator for the dropout masks."""
        x, tape = torch.cat([obs, action], dim=-1), Tape([], [], [])
        last = len(self._wb) - 1
        for k, (weight, bias) in enumerate(self._wb):
            mask = dropout_mask(x, self.dropout) if self._dropped(k) else None
            if mask is not None:
                x = x * mask
            tape.inputs.append(x)
            tape.masks.append(mask)
            x = F.linear(x, weight, bias)
            if k < last:
                x = torch.relu(x)
            tape.outputs.append(x)
        return x.squeeze(-1), tape

    def numpy_q(self):
        """The mean-weight estimate (dropout off) in numpy, on views of the live parameters, as
        `Actor.numpy_policy`: (obs (n, d), u (n, a)) -> Q (n,)."""
        weights = _numpy_weights(self.layers)

        def q(obs: np.ndarray, u: np.ndarray) -> np.ndarray:
            x = np.concatenate([np.asarray(obs, dtype=np.float32),
                                np.asarray(u, dtype=np.float32)], axis=-1)
            return _numpy_relu_stack(weights, x)[:, 0]

        return q

    def param_grads(self, tape: Tape, grad_q: torch.Tensor,
                    out: list[torch.Tensor] | None = None) -> list[torch.Tensor]:
        """Gradients of the parameters from the loss's gradient with respect to Q (n,); `out`:
        see `backward`."""
        return backward(self._wb, tape, grad_q.unsqueeze(-1), out=out)[0]

    def action_grad(self, tape: Tape, grad_q: torch.Tensor, act_dim: int) -> torch.Tensor:
        """Gradient with respect to the action input (n, act_dim), from that w.r.t. Q (n,)."""
        grad_x = backward(self._wb, tape, grad_q.unsqueeze(-1), params=False,
                          input_grad=True)[1]
        return grad_x[:, grad_x.shape[1] - act_dim:]


@torch.no_grad()
def mc_dropout_q(critic: Critic, obs: torch.Tensor, action: torch.Tensor,
                 samples: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean and standard deviation of Q over `samples` stochastic passes (dropout on)."""
    was_active = critic.dropout_active
    critic.set_dropout(True)
    draws = torch.stack([critic(obs, action) for _ in range(samples)])
    critic.set_dropout(was_active)
    return draws.mean(dim=0), draws.std(dim=0)
