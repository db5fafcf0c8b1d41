"""Adam (Kingma & Ba, 2015) over a fixed list of tensors, with gradients passed in.

The same update as torch.optim.Adam (no AMSGrad, no weight decay). The parameters are moved
into one flat tensor (each becomes a view of it, `flatten_parameters_`), so that a step is six
elementwise ops on one tensor: torch's optimiser spends ~0.15 ms of bookkeeping per step, and
even its multi-tensor (`_foreach_`) ops loop over the tensors one by one on a CPU (0.19 ms per
step for the critic's eight), more than the maths for networks of this size, and DDPG steps
two optimisers per environment step. Per element the arithmetic is the same
(tests/test_agent.py checks it against torch.optim.Adam).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import torch


def flatten_parameters_(params: list[torch.Tensor]) -> torch.Tensor:
    """Copy `params` into one new flat tensor, in order, and make each a view of it (in place:
    a module's parameters stay the same objects, and `load_state_dict`'s copies land in the flat
    tensor). Returns the flat tensor. Views taken before the call (e.g. numpy arrays of the
    weights) keep pointing at the old storage: take them afterwards."""
    with torch.no_grad():
        flat = torch.cat([p.detach().reshape(-1) for p in params])
        offset = 0
        for p in params:
            p.data = flat[offset:offset + p.numel()].view_as(p)
            offset += p.numel()
    return flat


def flat_gradient(grads: list[torch.Tensor]) -> torch.Tensor:
    """The per-parameter gradients as one flat tensor, in the order of flatten_parameters_."""
    return torch.cat([g.reshape(-1) for g in grads])


class Adam:
    def __init__(self, params: Iterable[torch.Tensor], lr: float, betas=(0.9, 0.999),
                 eps: float = 1e-8):
        self.params = list(params)
        self.flat = flatten_parameters_(self.params)
        self.lr, self.eps = float(lr), float(eps)
        self.beta1, self.beta2 = (float(b) for b in betas)
        self.exp_avg = torch.zeros_like(self.flat)
        self.exp_avg_sq = torch.zeros_like(self.flat)
        # A flat gradient laid out as `flat`, and a view of it per parameter: a backward pass
        # that writes its gradients into the views (hev_rl/agent/networks.py `backward`) spares
        # the step the copy into one tensor.
        self.grad = torch.zeros_like(self.flat)
        self.grad_views = [g.view_as(p) for g, p in zip(self._split(self.grad), self.params,
                                                        strict=True)]
        self.steps = 0

    @torch.no_grad()
    def step(self, grads: list[torch.Tensor]) -> None:
        """One step with the gradients of `params`, one tensor per parameter, in order (or
        `grad_views` itself, written by a backward pass: then they are read in place)."""
        grad = self.grad if grads is self.grad_views else flat_gradient(grads)
        self.steps += 1
        self.exp_avg.lerp_(grad, 1.0 - self.beta1)
        self.exp_avg_sq.mul_(self.beta2)
        self.exp_avg_sq.addcmul_(grad, grad, value=1.0 - self.beta2)
        bias1 = 1.0 - self.beta1 ** self.steps
        bias2 = 1.0 - self.beta2 ** self.steps
        denom = self.exp_avg_sq.sqrt()
        denom.div_(math.sqrt(bias2))
        denom.add_(self.eps)
        self.flat.addcdiv_(self.exp_avg, denom, value=-self.lr / bias1)

    def _split(self, flat: torch.Tensor) -> list[torch.Tensor]:
        return list(flat.split([p.numel() for p in self.params]))

    def state_dict(self) -> dict[str, Any]:
        # One tensor per parameter, as the format has always been (checkpoints stay readable).
        return {"exp_avg": [t.reshape(p.shape).clone()
                            for t, p in zip(self._split(self.exp_avg), self.params, strict=True)],
                "exp_avg_sq": [t.reshape(p.shape).clone()
                               for t, p in zip(self._split(self.exp_avg_sq), self.params,
                                               strict=True)],
                "steps": self.steps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for flat, saved in ((self.exp_avg, state["exp_avg"]),
                            (self.exp_avg_sq, state["exp_avg_sq"])):
            for dst, src in zip(self._split(flat), list(saved), strict=True):
                dst.copy_(src.reshape(-1))
        self.steps = int(state["steps"])
