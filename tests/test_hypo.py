"""HYPO's pieces against hand-computed values, and its wiring into the PPO core."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.base import AlgorithmError
from agents.hypo import (
    HYPO,
    HYPOConfig,
    agent_weight,
    demo_weight,
    eta_schedule,
    guider_weights,
    kl_coef_schedule,
    log_prob_features,
    pu_loss,
)
from agents.nets import CategoricalDist, DiagGaussian
from agents.rollout import Demonstrations, Rollout


def _sig(x):
    return 1 / (1 + math.exp(-x))


def test_pu_loss_by_hand():
    ld, la, eta = torch.tensor([0.0, 2.0]), torch.tensor([-1.0]), 0.3
    pos = (-math.log(_sig(0.0)) - math.log(_sig(2.0))) / 2            # E_D[-log d]
    neg_agent = -math.log(1 - _sig(-1.0))                               # E_B[-log(1-d)]
    neg_demo = (-math.log(1 - _sig(0.0)) - math.log(1 - _sig(2.0))) / 2  # E_D[-log(1-d)]
    expected = eta * pos + neg_agent - eta * neg_demo
    assert pu_loss(ld, la, eta).item() == pytest.approx(expected, abs=1e-6)


def test_nnpu_pushes_a_negative_unlabeled_risk_back():
    ld, la, eta = torch.tensor([-3.0]), torch.tensor([-6.0]), 0.8   # unlabeled part < 0
    unlabeled = -math.log(1 - _sig(-6.0)) - eta * (-math.log(1 - _sig(-3.0)))
    assert unlabeled < 0
    assert pu_loss(ld, la, eta, nnpu=True).item() == pytest.approx(-unlabeled, abs=1e-6)
    assert pu_loss(ld, la, eta, nnpu=False).item() != pytest.approx(-unlabeled, abs=1e-6)


def test_f_and_g():
    assert demo_weight(torch.tensor(0.5), 0.2, 6.0).item() == pytest.approx(6.0 - 0.2 / 0.25)
    assert agent_weight(torch.tensor(0.75)).item() == pytest.approx(4.0)


def test_guider_weights_batch_mean_and_per_sample_with_clipping():
    d_demo = torch.tensor([0.99, 0.5])   # 0.99 is clipped to 0.9
    d_agent = torch.tensor([0.0, 0.5])   # 0.0 is clipped to 0.1
    c = HYPOConfig(weight_mode="batch_mean")
    w_d, w_a = guider_weights(d_demo, d_agent, 0.2, c)
    md, ma = (0.9 + 0.5) / 2, (0.1 + 0.5) / 2
    assert w_d.item() == pytest.approx(max(0.0, (6.0 - 0.2 / (md * (1 - md))) / 10), abs=1e-6)
    assert w_a.item() == pytest.approx((1 / (1 - ma)) / 3, abs=1e-6)
    c = HYPOConfig(weight_mode="per_sample")
    w_d, w_a = guider_weights(d_demo, d_agent, 0.8, c)
    expected_d = [max(0.0, (6.0 - 0.8 / (0.9 * 0.1)) / 10), (6.0 - 0.8 / 0.25) / 10]
    torch.testing.assert_close(w_d, torch.tensor(expected_d))
    torch.testing.assert_close(w_a, torch.tensor([1 / 0.9 / 3, 2.0 / 3]))
    assert expected_d[0] == 0.0  # a confident d switches demo imitation off (clamp at 0)


def test_eta_and_kl_schedules():
    c = HYPOConfig()  # eta 0.2 -> 0.8 over 5e5; C 1.0 -> 0.02 over 5e5
    assert eta_schedule(0, c) == pytest.approx(0.2)
    assert eta_schedule(125_000, c) == pytest.approx(0.2)
    assert eta_schedule(250_000, c) == pytest.approx(0.4)
    assert eta_schedule(10**7, c) == pytest.approx(0.8)
    assert kl_coef_schedule(0, c) == pytest.approx(1.0)
    assert kl_coef_schedule(250_000, c) == pytest.approx(0.5)
    assert kl_coef_schedule(490_000, c) == pytest.approx(0.02)
    assert kl_coef_schedule(10**7, c) == pytest.approx(0.02)


def test_log_pi_b_features_gaussian_and_categorical():
    g = DiagGaussian(torch.tensor([[0.0, 1.0]]), torch.tensor([0.0, 0.0]))
    feats = log_prob_features(g, torch.tensor([[1.0, 1.0]]))
    c = -0.5 * math.log(2 * math.pi)
    torch.testing.assert_close(feats, torch.tensor([[c - 0.5, c]]))
    assert log_prob_features(g, torch.tensor([[100.0, 1.0]]))[0, 0].item() == -20.0  # clamped
    cat = CategoricalDist(torch.log(torch.tensor([[0.2, 0.8]])))
    torch.testing.assert_close(log_prob_features(cat, torch.tensor([1])), torch.tensor([[math.log(0.8)]]))


def _demos(space: gym.Space, n: int = 64) -> Demonstrations:
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, 4)).astype(np.float32)
    if isinstance(space, gym.spaces.Box):
        act = rng.uniform(-1, 1, size=(n, *space.shape)).astype(np.float32)
    else:
        act = rng.integers(0, space.n, size=n)
    starts = np.zeros(n, bool)
    starts[0] = True
    return Demonstrations(obs, act, starts)


def _rollout(algo: HYPO, steps: int = 16, envs: int = 2) -> Rollout:
    space = algo.action_space
    shape = space.shape if isinstance(space, gym.spaces.Box) else ()
    ro = Rollout(steps, envs, (4,), shape)
    rng = np.random.default_rng(1)
    for _ in range(steps):
        o = rng.normal(size=(envs, 4)).astype(np.float32)
        a, log_prob, value, ex = algo.act(o)
        ro.add(o, a, a, log_prob, value, rng.normal(size=envs), np.zeros(envs), np.zeros(envs),
               np.zeros(envs), ex)
    ro.finish(np.zeros(envs, np.float32))
    return ro


OBS = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
SPACES = [gym.spaces.Box(-1, 1, (2,), np.float32), gym.spaces.Discrete(3)]
SMALL = dict(rollout_steps=16, minibatch_size=16, update_epochs=1, batch_size=8, disc_steps=2, guider_steps=2,
             guider_pretrain_steps=5)


@pytest.mark.parametrize("space", SPACES, ids=["box", "discrete"])
@pytest.mark.parametrize("kl_target", ["collection", "fresh"])
def test_kl_gradient_reaches_the_agent_and_not_the_guider(space, kl_target):
    algo = HYPO(OBS, space, HYPOConfig(**SMALL, kl_target=kl_target), demos=_demos(space))
    with torch.no_grad():  # move the agent away from the guider it was copied from
        for p in algo.actor.parameters():
            p.add_(0.3 * torch.randn_like(p))
    ro = _rollout(algo)
    obs = algo.obs_normalizer(ro.flat("obs"))
    batch = {"obs": obs, **{k: ro.flat(k) for k in ro.extras}}
    dist = algo.actor(obs)
    loss, metrics = algo.extra_loss(batch, dist)
    algo.actor.zero_grad()
    algo.guider.zero_grad()
    loss.backward()
    agent_grads = [p.grad for p in algo.actor.parameters() if p.grad is not None]
    assert agent_grads and any(g.abs().sum() > 0 for g in agent_grads)
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in algo.guider.parameters())
    assert metrics["hypo/kl"] > 0


@pytest.mark.parametrize("space", SPACES, ids=["box", "discrete"])
@pytest.mark.parametrize("mode", ["batch_mean", "per_sample"])
def test_update_runs_and_logs_its_metrics(space, mode):
    torch.manual_seed(0)
    algo = HYPO(OBS, space, HYPOConfig(**SMALL, weight_mode=mode, per_dim_ratio=True), demos=_demos(space))
    metrics = algo.update(_rollout(algo))
    for key in ("hypo/eta", "hypo/kl_coef", "hypo/kl", "disc/acc_demo", "disc/acc_agent", "guider/weight_demo",
                "guider/weight_agent", "guider/bc_loss", "losses/policy_loss"):
        assert key in metrics and math.isfinite(metrics[key]), key
    state = algo.state_dict()
    clone = HYPO(OBS, space, HYPOConfig(**SMALL, weight_mode=mode), demos=_demos(space))
    clone.load_state_dict(state)
    o = np.zeros((1, 4), np.float32)
    np.testing.assert_array_equal(clone.act(o, deterministic=True)[0], algo.act(o, deterministic=True)[0])


def test_agent_starts_from_the_pretrained_guider():
    space = SPACES[0]
    algo = HYPO(OBS, space, HYPOConfig(**SMALL, agent_log_std=None), demos=_demos(space))
    o = np.random.default_rng(2).normal(size=(5, 4)).astype(np.float32)
    x = algo.obs_normalizer(torch.as_tensor(o))
    torch.testing.assert_close(algo.actor(x).mean, algo.guider(x).mean)


def test_pretraining_fits_the_guider_std_only_when_asked():
    space = SPACES[0]
    kept = HYPO(OBS, space, HYPOConfig(**SMALL, log_std_init=0.0), demos=_demos(space))
    assert torch.all(kept.guider.log_std == 0.0)  # mean fitted, std kept: the KL leaves the agent room to explore
    assert kept.guider.log_std.requires_grad  # and it learns online
    fitted = HYPO(OBS, space, HYPOConfig(**SMALL, log_std_init=0.0, pretrain_fits_std=True), demos=_demos(space))
    assert not torch.all(fitted.guider.log_std == 0.0)


def test_bad_demos_and_config():
    with pytest.raises(AlgorithmError, match="demonstrations"):
        HYPO(OBS, SPACES[0], HYPOConfig(**SMALL), demos=None)
    with pytest.raises(AlgorithmError, match="weight_mode"):
        HYPO(OBS, SPACES[0], HYPOConfig(**SMALL, weight_mode="median"), demos=_demos(SPACES[0]))
    wrong = _demos(SPACES[0])
    wrong.observations = np.zeros((64, 7), np.float32)
    with pytest.raises(AlgorithmError, match="dims"):
        HYPO(OBS, SPACES[0], HYPOConfig(**SMALL), demos=wrong)
