"""The trust-region step of TRPO (Schulman et al. 2015), usable by any algorithm.

Minimize a surrogate loss ``L(theta)`` subject to ``KL(pi_ref || pi_theta) <= max_kl``: the natural
gradient direction by conjugate gradient on Fisher-vector products (the Hessian of the KL at the
current parameters, plus ``damping``), scaled to the trust region's edge, then a backtracking line
search that accepts the first step that lowers the loss by at least ``accept_ratio`` of the
first-order prediction and keeps the KL within the bound. If none does, the parameters are left as
they were.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torch import nn


def flat_grad(y: torch.Tensor, params: Sequence[nn.Parameter], create_graph: bool = False,
              retain_graph: bool | None = None) -> torch.Tensor:
    """``dy/dparams`` as one flat vector (zeros for parameters ``y`` does not depend on)."""
    grads = torch.autograd.grad(y, list(params), create_graph=create_graph, retain_graph=retain_graph,
                                allow_unused=True)
    return torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(grads, params,
                                                                                            strict=True)])


def get_flat(params: Sequence[nn.Parameter]) -> torch.Tensor:
    return torch.cat([p.detach().reshape(-1) for p in params])


def set_flat(params: Sequence[nn.Parameter], flat: torch.Tensor) -> None:
    offset = 0
    with torch.no_grad():
        for p in params:
            n = p.numel()
            p.copy_(flat[offset : offset + n].view_as(p))
            offset += n


def conjugate_gradient(matvec: Callable[[torch.Tensor], torch.Tensor], b: torch.Tensor, iters: int = 10,
                       tol: float = 1e-10) -> torch.Tensor:
    """Approximately solve ``A x = b`` for a symmetric positive-definite ``A`` given as ``matvec``."""
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rr = r.dot(r)
    for _ in range(iters):
        if rr < tol:
            break
        ap = matvec(p)
        alpha = rr / p.dot(ap)
        x += alpha * p
        r -= alpha * ap
        rr_new = r.dot(r)
        p = r + (rr_new / rr) * p
        rr = rr_new
    return x


@dataclass
class TRPOResult:
    """What one trust-region step did."""

    accepted: bool
    """A step was taken (False: the line search failed and the parameters are unchanged)."""
    kl: float
    """KL of the accepted step (0 if none)."""
    improvement: float
    """Decrease of the surrogate loss."""
    expected_improvement: float
    """First-order prediction of the decrease for the full step."""
    step_fraction: float
    """Fraction of the full step taken (0.5 ** backtracks)."""


def trpo_step(params: Sequence[nn.Parameter], loss_fn: Callable[[], torch.Tensor],
              kl_fn: Callable[[], torch.Tensor], max_kl: float, damping: float = 0.1, cg_iters: int = 10,
              backtracks: int = 10, accept_ratio: float = 0.1) -> TRPOResult:
    """One TRPO step on ``params``.

    ``loss_fn()`` is the surrogate loss to minimize at the current parameters; ``kl_fn()`` the mean
    ``KL(pi_ref || pi_params)`` against a fixed reference (0 with zero gradient at the start).
    """
    params = list(params)
    loss = loss_fn()
    grad = flat_grad(loss, params).detach()
    if not torch.isfinite(grad).all() or grad.abs().max() == 0:
        return TRPOResult(False, 0.0, 0.0, 0.0, 0.0)
    kl_grad = flat_grad(kl_fn(), params, create_graph=True)

    def fisher_vector(v: torch.Tensor) -> torch.Tensor:
        # The KL's gradient graph is kept: conjugate gradient asks for several products.
        return flat_grad(kl_grad.dot(v), params, retain_graph=True).detach() + damping * v

    direction = conjugate_gradient(fisher_vector, -grad, cg_iters)
    shs = 0.5 * direction.dot(fisher_vector(direction))
    if not torch.isfinite(shs) or shs <= 0:
        return TRPOResult(False, 0.0, 0.0, 0.0, 0.0)
    full_step = direction * torch.sqrt(max_kl / shs)
    expected = float(-grad.dot(full_step))
    old = get_flat(params)
    old_loss = float(loss.detach())
    fraction = 1.0
    for _ in range(backtracks):
        set_flat(params, old + fraction * full_step)
        with torch.no_grad():
            new_loss = float(loss_fn())
            kl = float(kl_fn())
        improvement = old_loss - new_loss
        if (kl <= max_kl and improvement > 0 and improvement / max(expected * fraction, 1e-12) > accept_ratio
                and torch.isfinite(torch.tensor(new_loss))):
            return TRPOResult(True, kl, improvement, expected, fraction)
        fraction *= 0.5
    set_flat(params, old)
    return TRPOResult(False, 0.0, 0.0, expected, 0.0)
