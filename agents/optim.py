"""Adam over one flat parameter buffer.

The nets here are small (a few thousand weights), so an optimizer step costs what its Python and
per-tensor dispatch cost, not what its arithmetic costs: ``torch.optim.Adam`` (even fused) spends
about ten times longer in bookkeeping than in its kernel. :class:`FlatAdam` moves the parameters
into one contiguous buffer (each parameter becomes a view of it) and keeps their gradients in a
second one, so zeroing, the global gradient norm and the Adam update are a handful of operations
on two tensors. The arithmetic is ``torch.optim.Adam``'s (bias-corrected, ``eps`` outside the
square root); a unit test compares the two step by step.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import torch
from torch import nn


class FlatAdam:
    """Adam whose parameters and gradients live in two flat buffers.

    Autograd accumulates into an existing ``.grad`` in place, so the gradients land in the flat
    buffer as long as nobody replaces ``p.grad``; :meth:`zero_grad` therefore zeroes the buffer
    instead of setting gradients to ``None``. A parameter belongs to the last ``FlatAdam`` built
    over it.
    """

    def __init__(self, params: Iterable[nn.Parameter], lr: float, eps: float = 1e-8,
                 betas: tuple[float, float] = (0.9, 0.999)) -> None:
        unique: dict[int, nn.Parameter] = {}
        for p in params:
            unique.setdefault(id(p), p)
        self.params = list(unique.values())
        total = sum(p.numel() for p in self.params)
        self.flat = torch.zeros(total)
        self.flat_grad = torch.zeros(total)
        offset = 0
        for p in self.params:
            n = p.numel()
            self.flat[offset : offset + n].copy_(p.detach().reshape(-1))
            p.data = self.flat[offset : offset + n].view_as(p)
            p.grad = self.flat_grad[offset : offset + n].view_as(p)
            offset += n
        self.lr = float(lr)
        self.eps = float(eps)
        self.betas = (float(betas[0]), float(betas[1]))
        self.steps = 0
        self.exp_avg = torch.zeros(total)
        self.exp_avg_sq = torch.zeros(total)

    def zero_grad(self, set_to_none: bool = False) -> None:
        """Zero the gradient buffer (``set_to_none`` is accepted and ignored, see the class doc)."""
        self.flat_grad.zero_()

    def clip_grad_norm(self, max_norm: float) -> torch.Tensor:
        """Scale the gradients so their global L2 norm is at most ``max_norm``; returns the norm."""
        total = torch.linalg.vector_norm(self.flat_grad)
        self.flat_grad.mul_(torch.clamp(max_norm / (total + 1e-6), max=1.0))
        return total

    @torch.no_grad()
    def step(self) -> None:
        beta1, beta2 = self.betas
        self.steps += 1
        g = self.flat_grad
        self.exp_avg.mul_(beta1).add_(g, alpha=1.0 - beta1)
        self.exp_avg_sq.mul_(beta2).addcmul_(g, g, value=1.0 - beta2)
        bias1 = 1.0 - beta1**self.steps
        bias2 = 1.0 - beta2**self.steps
        denom = self.exp_avg_sq.sqrt().div_(math.sqrt(bias2)).add_(self.eps)
        self.flat.addcdiv_(self.exp_avg, denom, value=-self.lr / bias1)

    def state_dict(self) -> dict[str, Any]:
        return {"kind": "flat_adam", "steps": self.steps, "lr": self.lr, "exp_avg": self.exp_avg.clone(),
                "exp_avg_sq": self.exp_avg_sq.clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != "flat_adam" or state["exp_avg"].shape != self.exp_avg.shape:
            raise ValueError("optimizer state does not belong to these parameters")
        self.steps = int(state["steps"])
        self.lr = float(state["lr"])
        self.exp_avg.copy_(state["exp_avg"])
        self.exp_avg_sq.copy_(state["exp_avg_sq"])
