"""PPO's loss for a diagonal Gaussian policy as one autograd node with a closed-form gradient.

For a minibatch of 64 transitions the loss is some forty tiny tensor operations, and recording
and replaying them through autograd costs more than the two networks' forward and backward
passes together. The loss's gradient with respect to the networks' outputs (the Gaussian mean,
its log-std and the value) has a short closed form, so :class:`GaussianPPOLoss` computes loss
and gradient together in its forward pass and hands the gradient back in ``backward``.

It is the same loss as :meth:`agents.ppo.PPO.policy_loss`, ``value_loss`` and the entropy bonus
(both ratio modes, both value-loss modes); ``tests/test_core_math.py`` checks value and gradient
against autograd through the plain implementation. Where the surrogate's two terms tie (the
ratio inside the clip range) both carry the same gradient, so the tie rule does not matter.
"""

from __future__ import annotations

import math

import torch

HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class GaussianPPOLoss(torch.autograd.Function):
    """``loss = policy_loss - ent_coef * entropy + vf_coef * value_loss`` and its gradient.

    Inputs: ``mean`` and ``log_std`` ``[B, D]`` (log_std expanded), ``values`` ``[B]`` carry
    gradients; the rest are constants. Outputs: the loss (differentiable) and the metrics
    ``(policy_loss, value_loss, entropy, log_ratio, clip_fraction)`` (not differentiable).
    """

    @staticmethod
    def forward(  # noqa: PLR0913 - the loss has this many ingredients
        ctx,
        mean: torch.Tensor,
        log_std: torch.Tensor,
        values: torch.Tensor,
        actions: torch.Tensor,
        old_log_probs: torch.Tensor,
        advantages: torch.Tensor,
        returns: torch.Tensor,
        old_values: torch.Tensor,
        clip_coef: float,
        ent_coef: float,
        vf_coef: float,
        clip_vloss: bool,
        per_dim_ratio: bool,
        entropy_divisor: int,
    ):
        batch, dims = mean.shape
        inv_std = torch.exp(-log_std)
        z = (actions - mean) * inv_std
        lp_per_dim = -0.5 * z * z - log_std - HALF_LOG_2PI
        if per_dim_ratio:
            log_ratio = lp_per_dim - old_log_probs  # old_log_probs: [B, D]
            adv = advantages.unsqueeze(-1)
            count = batch * dims
        else:
            log_ratio = lp_per_dim.sum(-1) - old_log_probs
            adv = advantages
            count = batch
        ratio = torch.exp(log_ratio)
        neg_adv = -adv
        unclipped = neg_adv * ratio
        clipped = neg_adv * torch.clamp(ratio, 1.0 - clip_coef, 1.0 + clip_coef)
        policy_loss = torch.maximum(unclipped, clipped).mean()
        # dL/dlog pi: the unclipped term carries the gradient where it is the larger one.
        g_lp = torch.where(unclipped >= clipped, unclipped, 0.0) / count
        if not per_dim_ratio:
            g_lp = g_lp.unsqueeze(-1)
        grad_mean = g_lp * z * inv_std
        grad_log_std = g_lp * (z * z - 1.0) - ent_coef / (batch * entropy_divisor)
        entropy = (0.5 + HALF_LOG_2PI + log_std).sum(-1).mean() / entropy_divisor

        diff = values - returns
        if clip_vloss:
            v_clipped = old_values + torch.clamp(values - old_values, -clip_coef, clip_coef)
            sq, sq_clipped = diff * diff, (v_clipped - returns) ** 2
            value_loss = 0.5 * torch.maximum(sq, sq_clipped).mean()
            grad_values = torch.where(sq >= sq_clipped, diff, 0.0) * (vf_coef / batch)
        else:
            value_loss = 0.5 * (diff * diff).mean()
            grad_values = diff * (vf_coef / batch)

        loss = policy_loss - ent_coef * entropy + vf_coef * value_loss
        clip_fraction = ((ratio - 1.0).abs() > clip_coef).float().mean()
        ctx.save_for_backward(grad_mean, grad_log_std, grad_values)
        ctx.mark_non_differentiable(policy_loss, value_loss, entropy, log_ratio, clip_fraction)
        return loss, policy_loss, value_loss, entropy, log_ratio, clip_fraction

    @staticmethod
    def backward(ctx, grad_loss, *unused):
        grad_mean, grad_log_std, grad_values = ctx.saved_tensors
        return (grad_mean * grad_loss, grad_log_std * grad_loss, grad_values * grad_loss) + (None,) * 11
