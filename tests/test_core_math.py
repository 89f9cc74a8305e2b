"""Unit tests of the shared core's math against hand-computed values."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents.nets import CategoricalDist, DiagGaussian, ObsNormalizer
from agents.ppo import PPO, PPOConfig
from agents.rollout import Rollout, compute_gae


def test_gae_truncated_and_terminated_in_one_rollout():
    # One env, 5 steps: episode A ends by truncation at t=1 (bootstrap from V(final)=10),
    # episode B terminates at t=3 (no bootstrap), episode C runs on past the rollout (V(last)=4).
    gamma, lam = 0.9, 0.5
    r = torch.tensor([[1.0], [2.0], [0.0], [3.0], [1.0]])
    v = torch.tensor([[0.5], [1.0], [2.0], [1.5], [1.0]])
    next_v = torch.tensor([[1.0], [10.0], [1.5], [99.0], [4.0]])  # t=3's 99 must be ignored (terminated)
    term = torch.tensor([[0.0], [0.0], [0.0], [1.0], [0.0]])
    ended = torch.tensor([[0.0], [1.0], [0.0], [1.0], [0.0]])
    adv, ret = compute_gae(r, v, next_v, term, ended, gamma, lam)
    d = [1 + 0.9 * 1.0 - 0.5, 2 + 0.9 * 10 - 1.0, 0 + 0.9 * 1.5 - 2.0, 3 - 1.5, 1 + 0.9 * 4 - 1.0]
    a4 = d[4]
    a3 = d[3]  # trace cut: episode ended at t=3
    a2 = d[2] + 0.45 * a3
    a1 = d[1]  # trace cut at the truncation
    a0 = d[0] + 0.45 * a1
    expected = torch.tensor([[a0], [a1], [a2], [a3], [a4]])
    torch.testing.assert_close(adv, expected)
    torch.testing.assert_close(ret, expected + v)


def test_rollout_finish_uses_final_value_only_where_the_episode_ended():
    ro = Rollout(3, 2, (1,), (1,))
    z = np.zeros(2, np.float32)
    for t in range(3):
        ro.add(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)), z, np.array([t, 10 + t], np.float32), z,
               np.array([0, t == 1]), np.array([t == 0, 0]), np.array([7.0 if t == 0 else 0.0, 0.0], np.float32))
    ro.finish(np.array([5.0, 6.0], np.float32))
    # env 0: truncated at t=0 -> 7 (V(final obs)); then values[t+1]; last -> 5
    torch.testing.assert_close(ro.next_values[:, 0], torch.tensor([7.0, 2.0, 5.0]))
    # env 1: terminated at t=1 -> stays 0 (unused), others the next value / last value
    torch.testing.assert_close(ro.next_values[:, 1], torch.tensor([11.0, 0.0, 6.0]))


def test_gaussian_log_prob_entropy_kl_closed_form():
    p = DiagGaussian(torch.tensor([[0.0, 1.0]]), torch.tensor([0.0, math.log(2.0)]))
    q = DiagGaussian(torch.tensor([[1.0, -1.0]]), torch.tensor([math.log(0.5), 0.0]))
    a = torch.tensor([[0.5, 2.0]])
    lp = (-0.5 * 0.25 - 0.5 * math.log(2 * math.pi)) + (-0.5 * 0.25 - math.log(2.0) - 0.5 * math.log(2 * math.pi))
    assert p.log_prob(a).item() == pytest.approx(lp, abs=1e-6)
    ent = (0.5 + 0.5 * math.log(2 * math.pi)) * 2 + math.log(2.0)
    assert p.entropy().item() == pytest.approx(ent, abs=1e-6)
    # KL(N(m1,s1)||N(m2,s2)) = log(s2/s1) + (s1^2 + (m1-m2)^2) / (2 s2^2) - 1/2, per dimension
    kl0 = math.log(0.5 / 1.0) + (1.0 + 1.0) / (2 * 0.25) - 0.5
    kl1 = math.log(1.0 / 2.0) + (4.0 + 4.0) / 2.0 - 0.5
    torch.testing.assert_close(p.kl_per_dim(q), torch.tensor([[kl0, kl1]]))
    assert p.kl(q).item() == pytest.approx(kl0 + kl1, abs=1e-5)
    assert p.kl(p).item() == pytest.approx(0.0, abs=1e-7)


def test_categorical_kl_entropy_closed_form():
    p = CategoricalDist(torch.log(torch.tensor([[0.5, 0.25, 0.25]])))
    q = CategoricalDist(torch.log(torch.tensor([[0.25, 0.25, 0.5]])))
    kl = 0.5 * math.log(2) + 0.25 * 0 + 0.25 * math.log(0.5)
    assert p.kl(q).item() == pytest.approx(kl, abs=1e-6)
    assert p.entropy().item() == pytest.approx(-(0.5 * math.log(0.5) + 0.5 * math.log(0.25)), abs=1e-6)
    assert p.log_prob(torch.tensor([1])).item() == pytest.approx(math.log(0.25), abs=1e-6)
    assert p.log_prob_per_dim(torch.tensor([0])).shape == (1, 1)


def _ppo(**kw) -> PPO:
    obs = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    act = gym.spaces.Box(-1, 1, (2,), np.float32)
    return PPO(obs, act, PPOConfig(**kw))


def test_clipped_surrogate_by_hand():
    algo = _ppo()
    # A "distribution" whose log-prob is chosen so the ratios are 1.5 and 0.5.
    old = torch.zeros(2)

    class Fixed:
        def log_prob(self, a):
            return torch.log(torch.tensor([1.5, 0.5]))

    adv = torch.tensor([1.0, -2.0])
    loss, log_ratio, clipped = algo.policy_loss(Fixed(), torch.zeros(2, 2), old, adv)
    # sample 0: A>0, ratio 1.5 clipped to 1.2 -> -1.2 ; sample 1: A<0, ratio 0.5 clipped to 0.8 -> max(1.0, 1.6) = 1.6
    assert loss.item() == pytest.approx((-1.2 + 1.6) / 2, abs=1e-6)
    assert clipped.item() == 1.0


def test_per_dim_ratio_clips_each_dimension():
    algo = _ppo(per_dim_ratio=True)

    class Fixed:
        def log_prob_per_dim(self, a):
            return torch.log(torch.tensor([[1.5, 1.0]]))

    loss, _, clipped = algo.policy_loss(Fixed(), torch.zeros(1, 2), torch.zeros(1, 2), torch.tensor([1.0]))
    assert loss.item() == pytest.approx(-(1.2 + 1.0) / 2, abs=1e-6)
    assert clipped.item() == 0.5


def test_value_loss_plain_and_clipped():
    v, old, ret = torch.tensor([1.0, 0.0]), torch.tensor([0.0, 0.0]), torch.tensor([2.0, 1.0])
    assert _ppo().value_loss(v, old, ret).item() == pytest.approx(0.5 * (1 + 1) / 2)
    # clipped: value 1.0 clipped to 0.2 -> (0.2-2)^2 = 3.24 > 1 ; second unchanged
    assert _ppo(clip_vloss=True).value_loss(v, old, ret).item() == pytest.approx(0.5 * (3.24 + 1) / 2)


def test_flat_adam_clips_the_global_gradient_norm():
    from agents.optim import FlatAdam

    p1, p2 = torch.nn.Parameter(torch.zeros(2)), torch.nn.Parameter(torch.zeros(1))
    opt = FlatAdam([p1, p2], lr=0.1)
    (3.0 * p1[0] + 4.0 * p2[0]).backward()  # gradients (3, 0) and (4): norm 5
    assert p1.grad.tolist() == [3.0, 0.0] and p2.grad.tolist() == [4.0]  # accumulated into the flat buffer
    assert opt.clip_grad_norm(1.0).item() == pytest.approx(5.0)
    assert torch.linalg.vector_norm(torch.cat([p1.grad, p2.grad])).item() == pytest.approx(1.0, abs=1e-5)
    opt.zero_grad()
    assert p1.grad.abs().sum().item() == 0.0


def test_flat_adam_matches_torch_adam_step_by_step():
    from agents.optim import FlatAdam

    torch.manual_seed(0)
    net_a = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Tanh(), torch.nn.Linear(4, 2))
    net_b = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Tanh(), torch.nn.Linear(4, 2))
    net_b.load_state_dict(net_a.state_dict())
    ours = FlatAdam(net_a.parameters(), lr=0.01, eps=1e-5)
    ref = torch.optim.Adam(net_b.parameters(), lr=0.01, eps=1e-5)
    x = torch.randn(16, 3)
    for _ in range(5):
        for net, opt in ((net_a, ours), (net_b, ref)):
            opt.zero_grad()
            net(x).pow(2).mean().backward()
            opt.step()
    for pa, pb in zip(net_a.parameters(), net_b.parameters(), strict=True):
        torch.testing.assert_close(pa, pb, atol=1e-6, rtol=1e-5)
    state = ours.state_dict()
    again = FlatAdam(net_a.parameters(), lr=0.5)
    again.load_state_dict(state)
    assert again.steps == 5 and again.lr == 0.01


def test_obs_normalizer_running_stats_match_numpy():
    norm = ObsNormalizer((2,), eps=1e-12)
    a, b = np.random.default_rng(0).normal(size=(2, 50, 2)) * [1.0, 3.0] + [2.0, -1.0]
    norm.update(a)
    norm.update(b)
    both = np.concatenate([a, b])
    np.testing.assert_allclose(norm.mean.numpy(), both.mean(0), rtol=1e-6)
    np.testing.assert_allclose(norm.var.numpy(), both.var(0), rtol=1e-6)
    out = norm(torch.tensor([[100.0, 0.0]]))
    assert out[0, 0].item() == 10.0  # clipped at 10


def test_ppo_update_is_deterministic_under_a_seed():
    def once():
        torch.manual_seed(0)
        algo = _ppo(rollout_steps=16, minibatch_size=8, update_epochs=2)
        ro = Rollout(16, 2, (3,), (2,))
        rng = np.random.default_rng(0)
        for _ in range(16):
            o = rng.normal(size=(2, 3)).astype(np.float32)
            a, log_prob, value, _ = algo.act(o)
            ro.add(o, a, a, log_prob, value, rng.normal(size=2), np.zeros(2), np.zeros(2), np.zeros(2))
        ro.finish(np.zeros(2, np.float32))
        return algo.update(ro)

    assert once() == once()


# ---------------------------------------------------------------- frozen numpy copies for acting
def _random_obs(n: int, dim: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n, dim)).astype(np.float32)


@pytest.mark.parametrize("space", [gym.spaces.Box(-1, 1, (3,)), gym.spaces.Discrete(5)], ids=["box", "discrete"])
@pytest.mark.parametrize("tanh_mean", [False, True])
def test_numpy_actor_matches_the_torch_actor(space, tanh_mean):
    from agents.nets import Actor, NumpyActor

    torch.manual_seed(0)
    actor = Actor(4, space, (16, 16), "tanh", log_std_init=-0.3, tanh_mean=tanh_mean)
    with torch.no_grad():  # make the output layer matter (it is initialized tiny)
        actor.net[-1].weight.mul_(100.0)
    frozen = NumpyActor(actor)
    x = _random_obs(7, 4)
    with torch.no_grad():
        dist = actor(torch.as_tensor(x))
        for key, value in dist.params().items():
            np.testing.assert_allclose(frozen.params(x)[key], value.expand_as(dist.params()[key]).numpy(), atol=1e-5)
        for deterministic in (True, False):
            action, log_prob = frozen.act(x, np.random.default_rng(1), deterministic)
            assert action.shape == ((7,) if space.shape == () else (7, 3))
            np.testing.assert_allclose(log_prob, dist.log_prob(torch.as_tensor(action)).numpy(), atol=1e-5)
        np.testing.assert_allclose(frozen.act(x, np.random.default_rng(1), True)[0], dist.mode().numpy(), atol=1e-5)


def test_numpy_categorical_samples_follow_the_probabilities():
    from agents.nets import Actor, NumpyActor

    actor = Actor(2, gym.spaces.Discrete(3), (8,))
    with torch.no_grad():
        actor.net[-1].weight.zero_()
        actor.net[-1].bias.copy_(torch.log(torch.tensor([0.2, 0.5, 0.3])))
    x = np.zeros((20_000, 2), dtype=np.float32)
    action, _ = NumpyActor(actor).act(x, np.random.default_rng(0), deterministic=False)
    freq = np.bincount(action, minlength=3) / len(action)
    np.testing.assert_allclose(freq, [0.2, 0.5, 0.3], atol=0.015)  # 4.5 standard errors at n = 20,000


def test_acting_copies_follow_updates_and_normalization():
    space = gym.spaces.Box(-1, 1, (2,))
    obs_space = gym.spaces.Box(-np.inf, np.inf, (3,))
    algo = PPO(obs_space, space, PPOConfig(rollout_steps=8, minibatch_size=4, update_epochs=1))
    x = _random_obs(5, 3)
    before = algo.value(x)
    algo.update_obs_normalizer(x * 10 + 3)  # new statistics must reach the numpy normalizer
    with torch.no_grad():
        expected = algo.critic(algo.obs_normalizer(torch.as_tensor(x))).numpy()
    np.testing.assert_allclose(algo.value(x), expected, atol=1e-5)
    assert not np.allclose(algo.value(x), before)
    with torch.no_grad():
        algo.critic.net[-1].bias.add_(1.0)
    algo.refresh_acting()
    np.testing.assert_allclose(algo.value(x), expected + 1.0, atol=1e-5)


@pytest.mark.parametrize("per_dim_ratio", [False, True])
@pytest.mark.parametrize("clip_vloss", [False, True])
@pytest.mark.parametrize("average_action_dims", [False, True])
def test_closed_form_gaussian_loss_matches_autograd(per_dim_ratio, clip_vloss, average_action_dims):
    from agents.ppo_loss import GaussianPPOLoss

    cfg = dict(per_dim_ratio=per_dim_ratio, clip_vloss=clip_vloss, average_action_dims=average_action_dims,
               ent_coef=0.03, vf_coef=0.7, clip_coef=0.2)
    algo = _ppo(**cfg)
    g = torch.Generator().manual_seed(3)
    batch, dims = 32, 3
    mean0 = torch.randn(batch, dims, generator=g)
    log_std0 = torch.randn(dims, generator=g) * 0.3
    values0 = torch.randn(batch, generator=g)
    actions = mean0 + torch.randn(batch, dims, generator=g) * 0.7
    # Old log-probs spread so that many ratios fall outside the clip range on both sides.
    old = DiagGaussian(mean0, log_std0)
    shift = torch.randn(batch, dims, generator=g) * 0.4
    old_lp = old.log_prob_per_dim(actions) + shift if per_dim_ratio else old.log_prob(actions) + shift.sum(-1)
    adv = torch.randn(batch, generator=g)
    returns = torch.randn(batch, generator=g)
    old_values = values0 + torch.randn(batch, generator=g) * 0.5
    divisor = algo.action_dims

    def plain():
        mean, log_std, values = (t.clone().requires_grad_(True) for t in (mean0, log_std0, values0))
        dist = DiagGaussian(mean, log_std)
        pg, _, _ = algo.policy_loss(dist, actions, old_lp, adv)
        ent = dist.entropy().mean() / divisor
        v = algo.value_loss(values, old_values, returns)
        loss = pg - 0.03 * ent + 0.7 * v
        loss.backward()
        return loss, (mean.grad, log_std.grad, values.grad)

    def fused():
        mean, log_std, values = (t.clone().requires_grad_(True) for t in (mean0, log_std0, values0))
        loss, *_ = GaussianPPOLoss.apply(mean, log_std.expand_as(mean), values, actions, old_lp, adv, returns,
                                         old_values, 0.2, 0.03, 0.7, clip_vloss, per_dim_ratio, divisor)
        (2.0 * loss).backward()  # a non-unit upstream gradient must scale through
        return loss, (mean.grad / 2, log_std.grad / 2, values.grad / 2)

    loss_a, grads_a = plain()
    loss_b, grads_b = fused()
    torch.testing.assert_close(loss_b, loss_a)
    for a, b in zip(grads_a, grads_b, strict=True):
        torch.testing.assert_close(b, a, atol=1e-6, rtol=1e-5)


def test_mlp_forward_is_the_sequential_forward_to_the_bit_through_training_and_copies():
    """The MLP calls ``linear`` and the activation itself: it must keep seeing the live parameters after
    FlatAdam moves them into its flat buffer and steps them, after ``load_state_dict``, in a deep copy and
    after a dtype change, and give exactly what ``nn.Sequential`` gives on the same layers."""
    import copy

    from agents.nets import mlp
    from agents.optim import FlatAdam

    torch.manual_seed(0)
    for activation in ("tanh", "relu"):
        net = mlp(5, (8, 8), 2, activation)
        x = torch.randn(16, 5)

        def sequential(module, inputs):
            return torch.nn.Sequential.forward(module, inputs)

        assert torch.equal(net(x), sequential(net, x))
        opt = FlatAdam(net.parameters(), lr=0.05)  # re-points every parameter's data at the flat buffer
        for _ in range(3):
            opt.zero_grad()
            net(x).pow(2).mean().backward()
            opt.step()
            assert torch.equal(net(x), sequential(net, x))
        other = mlp(5, (8, 8), 2, activation)
        other(x)  # built its steps before the load
        other.load_state_dict(net.state_dict())
        assert torch.equal(other(x), net(x))
        twin = copy.deepcopy(net)
        with torch.no_grad():
            twin[0].weight.add_(1.0)
        assert torch.equal(net(x), sequential(net, x)) and not torch.equal(twin(x), net(x))
        assert torch.equal(twin(x), sequential(twin, x))
        net.double()
        assert net(x.double()).dtype == torch.float64
        assert torch.equal(net(x.double()), sequential(net, x.double()))


def test_minibatch_step_reports_each_loss_under_its_own_name():
    """The five losses leave the step as one converted list: each must keep its name (by hand here, on the
    nets as they were before the step)."""
    torch.manual_seed(0)
    algo = _ppo(norm_adv=False)
    n = 8
    mb = {"obs": torch.randn(n, 3), "actions": torch.randn(n, 2), "returns": torch.randn(n) * 3.0,
          "old_values": torch.zeros(n), "advantages": torch.randn(n)}
    with torch.no_grad():
        dist = algo.actor(mb["obs"])
        mb["old_log_probs"] = dist.log_prob(mb["actions"]) - 0.3  # ratio e^0.3: outside the clip range
        ratio = torch.exp(dist.log_prob(mb["actions"]) - mb["old_log_probs"])
        adv = mb["advantages"]
        policy = torch.maximum(-adv * ratio, -adv * torch.clamp(ratio, 0.8, 1.2)).mean().item()
        value = 0.5 * ((algo.critic(mb["obs"]) - mb["returns"]) ** 2).mean().item()
        entropy = dist.entropy().mean().item()  # summed over the action dimensions (average_action_dims off)
        log_ratio = torch.full((n,), 0.3)
        kl = ((log_ratio.exp() - 1) - log_ratio).mean().item()
    metrics = algo.minibatch_step(mb)
    assert metrics["losses/policy_loss"] == pytest.approx(policy, rel=1e-5)
    assert metrics["losses/value_loss"] == pytest.approx(value, rel=1e-5)
    assert metrics["losses/entropy"] == pytest.approx(entropy, rel=1e-5)
    assert metrics["losses/approx_kl"] == pytest.approx(kl, rel=1e-4)
    assert metrics["losses/clipfrac"] == 1.0
