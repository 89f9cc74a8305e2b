"""HYPO's wiring, through the update as the training loop calls it, on tiny problems with known answers.

Each test builds a small rollout by hand (zero rewards and zero stored values, so the advantages are
exactly 0 and, with ``ent_coef=0``, the PPO terms put no gradient on the actor) and runs
``HYPO.update`` / ``extra_updates`` / ``extra_loss`` as ``hypo_bench.training`` does.

Mistake (applied by hand to agents/hypo.py) -> tests that fail (each one verified):

1. KL term's sign flipped                         -> test_kl_pulls_the_agent_mean_toward_the_guider,
                                                     test_kl_value_and_log_std_gradient_by_hand,
                                                     test_kl_std_agent_moves_the_mean_only
2. KL(guider||agent) instead of KL(agent||guider) -> test_kl_direction_keeps_a_matched_std,
                                                     test_kl_value_and_log_std_gradient_by_hand,
                                                     test_kl_std_agent_moves_the_mean_only
3. F and G swapped between demo and agent samples -> test_guider_weights_demo_by_f_and_agent_by_g
   (weights on the other NLL, outputs of guider_weights swapped, or F/G fed the other set's d)
4. PU labels swapped (demo/agent logits)          -> test_discriminator_separates_demos_from_agent_samples
5. log pi_agent fed to the discriminator          -> test_discriminator_sees_log_pi_b
6. eta frozen at eta_min (or never updated)       -> test_eta_and_c_follow_their_schedules_through_the_update
7. agent-buffer term dropped from the guider loss -> test_guider_learns_from_the_agent_buffer,
                                                     test_guider_weights_demo_by_f_and_agent_by_g
Old guider optimizer (one FlatAdam built before pre-training, log-std frozen by requires_grad_(False))
                                                  -> test_first_online_guider_step_is_guider_lr
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents.hypo as hypo_module
from agents.hypo import HYPO, HYPOConfig
from agents.nets import DiagGaussian
from agents.rollout import Demonstrations, Rollout

OBS = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
ACT1 = gym.spaces.Box(-1, 1, (1,), np.float32)
ACT2 = gym.spaces.Box(-1, 1, (2,), np.float32)
T, N = 8, 2  # rollout: 8 steps x 2 envs
# Tiny nets, no pre-training, no observation normalization, no entropy bonus, one step of everything.
TINY = dict(rollout_steps=T, minibatch_size=T * N, update_epochs=1, batch_size=16, disc_steps=1, guider_steps=1,
            guider_pretrain_steps=0, hidden=(8,), disc_hidden=(8,), normalize_obs=False, ent_coef=0.0,
            average_action_dims=True)  # the learner core's (the KL and entropy averaged over dimensions)


def _demos(obs: np.ndarray, actions: np.ndarray) -> Demonstrations:
    starts = np.zeros(len(obs), bool)
    starts[0] = True
    return Demonstrations(obs.astype(np.float32), actions.astype(np.float32), starts)


def _random_demos(act_dim: int, n: int = 64, action: float | None = None, seed: int = 0) -> Demonstrations:
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 2))
    acts = rng.uniform(-1, 1, size=(n, act_dim)) if action is None else np.full((n, act_dim), action)
    return _demos(obs, acts)


def _rollout(algo: HYPO, obs: np.ndarray | None = None, actions: np.ndarray | None = None,
             global_step: int = 0, seed: int = 1) -> Rollout:
    """A [T, N] rollout as the training loop fills it: ``act`` on each step, zero rewards and values.

    ``actions`` (``[T, N, act_dim]``) replaces the sampled actions (log-probs recomputed for them).
    """
    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(T, N, 2)).astype(np.float32) if obs is None else obs.astype(np.float32)
    act_dim = algo.action_space.shape[0]
    ro = Rollout(T, N, (2,), (act_dim,))
    ro.global_step = global_step
    zeros = np.zeros(N, np.float32)
    for t in range(T):
        a, log_prob, _, extras = algo.act(obs[t])
        if actions is not None:
            a = actions[t].astype(np.float32)
            with torch.no_grad():
                log_prob = algo.actor(algo.obs_normalizer(torch.as_tensor(obs[t]))).log_prob(torch.as_tensor(a))
            log_prob = log_prob.numpy()
        executed = np.clip(a, -1.0, 1.0)
        ro.add(obs[t], a, executed, log_prob, zeros, zeros, zeros, zeros, zeros, extras)
    ro.finish(zeros)
    return ro


def _agent_vs_stored_guider(algo: HYPO, ro: Rollout) -> tuple[DiagGaussian, DiagGaussian]:
    with torch.no_grad():
        agent = algo.actor(algo.obs_normalizer(ro.flat("obs")))
    guider = DiagGaussian(ro.flat("guider_mean"), ro.flat("guider_log_std"))
    return agent, guider


def _shift_agent_mean(algo: HYPO, shift: float) -> None:
    """Offset the agent's mean from the guider's (copied from it) by ``shift`` in every dimension."""
    with torch.no_grad():
        algo.actor.net[-1].bias.add_(shift)
    algo.refresh_acting()


# ------------------------------------------------------------------------------------------ agent: the KL term
def test_kl_pulls_the_agent_mean_toward_the_guider():
    """Zero advantages, C = 1 fixed: the update moves the agent's mean toward the guider, and the KL falls."""
    torch.manual_seed(0)
    config = HYPOConfig(**{**TINY, "update_epochs": 10}, learning_rate=3e-2, agent_log_std=None)
    algo = HYPO(OBS, ACT1, config, demos=_random_demos(1))
    _shift_agent_mean(algo, 0.5)
    ro = _rollout(algo)
    agent, guider = _agent_vs_stored_guider(algo, ro)
    gap_before = (agent.mean - guider.mean).abs().mean().item()
    kl_before = agent.kl(guider).mean().item()
    assert gap_before == pytest.approx(0.5, abs=1e-5)
    metrics = algo.update(ro)
    assert metrics["hypo/kl_coef"] == 1.0
    agent, guider = _agent_vs_stored_guider(algo, ro)
    assert (agent.mean - guider.mean).abs().mean().item() < 0.5 * gap_before
    assert agent.kl(guider).mean().item() < 0.5 * kl_before


def test_kl_direction_keeps_a_matched_std():
    """Same std, different means: d KL(agent||guider) / d log sigma_agent = sigma_a^2/sigma_b^2 - 1 = 0, so the
    agent's std stays put (KL(guider||agent) would widen it: its gradient is -(mu - mu_b)^2 / sigma_a^2)."""
    torch.manual_seed(0)
    config = HYPOConfig(**{**TINY, "update_epochs": 10}, learning_rate=3e-2, agent_log_std=None)
    algo = HYPO(OBS, ACT2, config, demos=_random_demos(2))
    _shift_agent_mean(algo, 0.8)
    ro = _rollout(algo)
    torch.testing.assert_close(algo.actor.log_std.detach(), ro.flat("guider_log_std")[0])
    log_std_before = algo.actor.log_std.detach().clone()
    mean_before = _agent_vs_stored_guider(algo, ro)[0].mean.clone()
    algo.update(ro)
    assert not torch.allclose(_agent_vs_stored_guider(algo, ro)[0].mean, mean_before)  # the KL did act
    torch.testing.assert_close(algo.actor.log_std.detach(), log_std_before, atol=1e-6, rtol=0)


def _hand_batch_and_dist(mu_a: float, mu_b: float, log_s_a: float, log_s_b: float, batch: int = 4):
    """A minibatch whose stored guider is N(mu_b, s_b) in both action dims, and the agent's N(mu_a, s_a)."""
    batch_dict = {
        "obs": torch.zeros(batch, 2),
        "guider_mean": torch.full((batch, 2), mu_b),
        "guider_log_std": torch.full((batch, 2), log_s_b),
    }
    mean = torch.full((batch, 2), mu_a, requires_grad=True)
    log_std = torch.full((2,), log_s_a, requires_grad=True)
    return batch_dict, DiagGaussian(mean, log_std), mean, log_std


def test_kl_value_and_log_std_gradient_by_hand():
    """C(t) * KL(agent||guider), averaged over batch and action dims, against its closed form.

    mu_a = 0.3, mu_b = -0.2, sigma_a = 0.5, sigma_b = 1 (per dimension):
    KL(a||b) = log(1/0.5) + (0.25 + 0.25)/2 - 1/2 = 0.4431 (KL(b||a) would be 1.3069),
    d/d log sigma_a = sigma_a^2/sigma_b^2 - 1 = -0.75 per dimension, d/d mu_a = (mu_a - mu_b)/sigma_b^2 = 0.5.
    C = 0.5 at step 500 of kl_steps = 1000; the loss averages over 2 dims (authors' code).
    """
    torch.manual_seed(0)
    config = HYPOConfig(**TINY, kl_steps=1000)
    algo = HYPO(OBS, ACT2, config, demos=_random_demos(2))
    algo.extra_updates(_rollout(algo, global_step=500))  # sets C as the loop does
    batch, dist, mean, log_std = _hand_batch_and_dist(0.3, -0.2, math.log(0.5), 0.0)
    loss, metrics = algo.extra_loss(batch, dist)
    kl_per_dim = math.log(1 / 0.5) + (0.25 + 0.5**2) / 2 - 0.5
    assert metrics["hypo/kl"] == pytest.approx(kl_per_dim, abs=1e-5)  # joint KL / 2 dims = per-dim KL
    assert loss.item() == pytest.approx(0.5 * kl_per_dim, abs=1e-5)
    loss.backward()
    # loss = C/(B*D) sum_{b,d} kl: each mean entry gets C/(B*D) * 0.5; the shared log-std C/D * (-0.75).
    torch.testing.assert_close(log_std.grad, torch.full((2,), 0.5 / 2 * (0.25 - 1.0)))
    torch.testing.assert_close(mean.grad, torch.full((4, 2), 0.5 / 8 * 0.5))


def test_kl_std_agent_moves_the_mean_only():
    """kl_std="agent": KL = avg (mu - mu_b)^2 / (2 sigma_a^2), no gradient on the agent's log-std.

    mu_a - mu_b = 0.5, sigma_a = 0.5: (0.25) / (2 * 0.25) = 0.5 per dimension, whatever sigma_b is.
    Through the update, the agent's std does not move although the guider's std differs.
    """
    torch.manual_seed(0)
    config = HYPOConfig(**{**TINY, "update_epochs": 10}, learning_rate=3e-2, kl_std="agent", agent_log_std=-0.5)
    algo = HYPO(OBS, ACT2, config, demos=_random_demos(2))
    ro = _rollout(algo)
    algo.extra_updates(ro)  # C = 1 at step 0
    batch, dist, mean, log_std = _hand_batch_and_dist(0.3, -0.2, math.log(0.5), 0.7)
    loss, metrics = algo.extra_loss(batch, dist)
    assert loss.item() == pytest.approx(0.25 / (2 * 0.25), abs=1e-5)
    loss.backward()
    assert log_std.grad is None or torch.all(log_std.grad == 0)
    torch.testing.assert_close(mean.grad, torch.full((4, 2), 0.5 / 0.25 / 8))  # (mu-mu_b)/sigma^2 / (B*D)

    _shift_agent_mean(algo, 0.5)
    ro = _rollout(algo, seed=3)
    log_std_before = algo.actor.log_std.detach().clone()
    assert not torch.allclose(ro.flat("guider_log_std")[0], log_std_before)  # the stds differ (0 vs -0.5)
    agent, guider = _agent_vs_stored_guider(algo, ro)
    gap_before = (agent.mean - guider.mean).abs().mean().item()
    algo.update(ro)
    agent, guider = _agent_vs_stored_guider(algo, ro)
    assert (agent.mean - guider.mean).abs().mean().item() < 0.5 * gap_before
    torch.testing.assert_close(algo.actor.log_std.detach(), log_std_before, atol=1e-6, rtol=0)


# ------------------------------------------------------------------------------------------ discriminator
def test_discriminator_separates_demos_from_agent_samples():
    """Demos act +0.8, the agent -0.8 (same state distribution): d(demo) > d(agent), both accuracies go up."""
    torch.manual_seed(0)
    config = HYPOConfig(**{**TINY, "disc_steps": 40}, disc_lr=1e-2)
    algo = HYPO(OBS, ACT1, config, demos=_random_demos(1, action=0.8))
    obs = torch.as_tensor(np.random.default_rng(5).normal(size=(32, 2)), dtype=torch.float32)

    def d_of(action: float) -> torch.Tensor:
        with torch.no_grad():
            return torch.sigmoid(algo._disc_logits(obs, torch.full((32, 1), action)))

    acc_before = ((d_of(0.8) > 0.5).float().mean() + (d_of(-0.8) < 0.5).float().mean()).item()
    ro = _rollout(algo, actions=np.full((T, N, 1), -0.8))
    algo.extra_updates(ro)
    metrics = algo.extra_updates(ro)
    assert metrics["disc/acc_demo"] >= 0.9 and metrics["disc/acc_agent"] >= 0.9
    assert metrics["disc/acc_demo"] + metrics["disc/acc_agent"] > acc_before
    assert d_of(0.8).mean() > 0.7 > 0.3 > d_of(-0.8).mean()


def test_discriminator_sees_log_pi_b(monkeypatch):
    """The discriminator's third input is log pi_b(a|s) per dim, under the current guider, not the agent."""
    torch.manual_seed(0)
    algo = HYPO(OBS, ACT2, HYPOConfig(**{**TINY, "guider_steps": 2, "disc_steps": 2}), demos=_random_demos(2))
    with torch.no_grad():  # make the agent differ from the guider (it also has log-std -0.5 vs 0)
        for p in algo.actor.parameters():
            p.add_(0.5 * torch.randn_like(p))
    algo.refresh_acting()
    seen: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
    original = algo.disc.forward

    def spy(obs, actions, log_pb):
        with torch.no_grad():
            for net in (algo.guider, algo.actor):
                dist = net(obs)
                z = (actions - dist.mean) / dist.std
                seen.append((log_pb, (-0.5 * z**2 - dist.log_std - 0.5 * math.log(2 * math.pi)).clamp(min=-20)))
        return original(obs, actions, log_pb)

    monkeypatch.setattr(algo.disc, "forward", spy)
    algo.update(_rollout(algo))
    assert len(seen) == 2 * (2 * 2 + 2 * 2)  # (disc steps + guider steps) x (demo, agent) x (guider, agent)
    for (fed, of_guider), (_, of_agent) in zip(seen[::2], seen[1::2], strict=True):
        assert fed.shape == of_guider.shape == (16, 2)
        torch.testing.assert_close(fed, of_guider)
        assert not torch.allclose(fed, of_agent, atol=1e-3)


# ------------------------------------------------------------------------------------------ guider
def _constant_disc(algo: HYPO, d_demo_like: float, d_agent_like: float) -> None:
    """A fixed discriminator: d = d_demo_like for actions > 0, d_agent_like otherwise (disc_steps must be 0)."""
    def forward(obs, actions, log_pb):
        logit = lambda p: math.log(p / (1 - p))  # noqa: E731
        return torch.where(actions[:, 0] > 0, logit(d_demo_like), logit(d_agent_like))

    algo.disc.forward = forward  # type: ignore[method-assign]


def test_guider_weights_demo_by_f_and_agent_by_g():
    """One state; demos act +1, the agent -1; d = 0.5 on demos, 0.9 on agent samples, eta = 0.2.

    Weights: demo F = (6 - 0.2/0.25)/10 = 0.52, agent G = (1/(1 - 0.9))/3 = 3.333. The weighted BC loss
    w_D (mu - 1)^2/2s^2 + w_B (mu + 1)^2/2s^2 has its minimum at mu = (w_D - w_B)/(w_D + w_B) = -0.730.
    (F, G swapped: +0.730; F of the agent's d, G of the demos': -0.276; no agent term: +1.)
    """
    torch.manual_seed(0)
    config = HYPOConfig(**{**TINY, "disc_steps": 0, "guider_steps": 400}, guider_lr=2e-2)
    state = np.zeros((64, 2))
    algo = HYPO(OBS, ACT1, config, demos=_demos(state, np.ones((64, 1))))
    _constant_disc(algo, 0.5, 0.9)
    ro = _rollout(algo, obs=np.zeros((T, N, 2)), actions=-np.ones((T, N, 1)))
    metrics = algo.extra_updates(ro)
    assert metrics["hypo/eta"] == pytest.approx(0.2)
    assert metrics["guider/weight_demo"] == pytest.approx(0.52, abs=1e-5)
    assert metrics["guider/weight_agent"] == pytest.approx(10 / 3, abs=1e-4)
    with torch.no_grad():
        mu = algo.guider(torch.zeros(1, 2)).mean.item()
    assert mu == pytest.approx((0.52 - 10 / 3) / (0.52 + 10 / 3), abs=0.01)


def test_guider_learns_from_the_agent_buffer():
    """Same seed, same demos, same (frozen) discriminator; only the agent's actions differ: so must the guider."""
    def guider_after(agent_action: float) -> torch.Tensor:
        torch.manual_seed(0)
        config = HYPOConfig(**{**TINY, "disc_steps": 0, "guider_steps": 5})
        algo = HYPO(OBS, ACT1, config, demos=_random_demos(1))
        algo.extra_updates(_rollout(algo, actions=np.full((T, N, 1), agent_action)))
        return torch.cat([p.detach().reshape(-1) for p in algo.guider.parameters()])

    same = guider_after(0.5)
    torch.testing.assert_close(guider_after(0.5), same)  # deterministic under the seed
    assert not torch.allclose(guider_after(-0.5), same)


def test_first_online_guider_step_is_guider_lr():
    """After pre-training (mean only), the first online Adam step moves each log-std coordinate by ~guider_lr.

    A shared optimizer that skipped the log-std for the 500 pre-training steps would step it by
    0.1 / sqrt(0.001 / (1 - 0.999^501)) = 2.0 x guider_lr (2.9 x after 2000 steps).
    """
    torch.manual_seed(0)
    config = HYPOConfig(**{**TINY, "guider_pretrain_steps": 500}, guider_lr=1e-3)
    algo = HYPO(OBS, ACT2, config, demos=_random_demos(2))
    assert torch.all(algo.guider.log_std == 0.0)  # pre-training left it alone
    before = algo.guider.log_std.detach().clone()
    algo.extra_updates(_rollout(algo))  # guider_steps = 1
    step = (algo.guider.log_std.detach() - before).abs()
    torch.testing.assert_close(step, torch.full_like(step, 1e-3), rtol=0.05, atol=0)


# ------------------------------------------------------------------------------------------ schedules
def test_eta_and_c_follow_their_schedules_through_the_update(monkeypatch):
    """eta = clip(0.8 step / 1000, 0.2, 0.8) and C = max(1 - step / 1000, 0.02), set from the rollout's step,
    are what the PU loss, the guider's F and the KL term use."""
    torch.manual_seed(0)
    config = HYPOConfig(**TINY, eta_steps=1000, kl_steps=1000)
    algo = HYPO(OBS, ACT1, config, demos=_random_demos(1))
    etas_in_pu: list[float] = []
    original_pu = hypo_module.pu_loss

    def pu_spy(logits_demo, logits_agent, eta, nnpu=False):
        etas_in_pu.append(eta)
        return original_pu(logits_demo, logits_agent, eta, nnpu)

    monkeypatch.setattr(hypo_module, "pu_loss", pu_spy)
    for step, eta, c in [(0, 0.2, 1.0), (250, 0.2, 0.75), (500, 0.4, 0.5), (750, 0.6, 0.25), (1000, 0.8, 0.02),
                         (5000, 0.8, 0.02)]:
        metrics = algo.update(_rollout(algo, global_step=step, seed=step))
        assert metrics["hypo/eta"] == pytest.approx(eta) and algo.eta == pytest.approx(eta), step
        assert metrics["hypo/kl_coef"] == pytest.approx(c) and algo.kl_coef_now == pytest.approx(c), step
        assert etas_in_pu[-1] == pytest.approx(eta), step
    # at eta = 0.8 the demo weight F is at most (6 - 0.8 / 0.25) / 10 = 0.28
    assert metrics["guider/weight_demo"] <= 0.28 + 1e-6
