"""The baselines (BC, GAIL, POfD, LOGO) and the TRPO step: each loss against hand-computed values, each
algorithm's wiring through its real update on a tiny problem with a known answer, and the learner core
they share with PPO and HYPO on every domain."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import SMOKE_DOMAIN_ARGS, SMOKE_DOMAIN_ENV

from agents.bc import BC, BCConfig
from agents.gail import GAIL, GAILConfig, discriminator_loss, gail_reward
from agents.logo import LOGO, LOGOConfig, delta_update
from agents.pofd import POfD, POfDConfig, lambda_schedule, mix_rewards
from agents.ppo import PPO, PPOConfig
from agents.rollout import Demonstrations, Rollout
from agents.trpo import conjugate_gradient, trpo_step
from hypo_bench.presets import LEARNER_CORE

OBS = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
ACT = gym.spaces.Box(-1, 1, (1,), np.float32)
DISCRETE = gym.spaces.Discrete(3)
T, N = 16, 4


def _demos(obs: np.ndarray, actions: np.ndarray) -> Demonstrations:
    starts = np.zeros(len(obs), bool)
    starts[0] = True
    return Demonstrations(obs.astype(np.float32), actions, starts)


def _const_demos(action: float = 0.8, n: int = 256, seed: int = 0) -> Demonstrations:
    obs = np.random.default_rng(seed).normal(size=(n, 2))
    return _demos(obs, np.full((n, 1), action, np.float32))


def _rollout(algo, rewards: float = 0.0, seed: int = 1, global_step: int = 0) -> Rollout:
    """A rollout as the loop fills it: ``act`` per step on random observations, a constant reward."""
    rng = np.random.default_rng(seed)
    shape = algo.action_space.shape if isinstance(algo.action_space, gym.spaces.Box) else ()
    ro = Rollout(T, N, (2,), shape)
    ro.global_step = global_step
    zeros = np.zeros(N, np.float32)
    for _ in range(T):
        obs = rng.normal(size=(N, 2)).astype(np.float32)
        step = algo.act(obs)
        executed = np.clip(step.actions, -1, 1) if shape else step.actions
        ro.add(obs, step.actions, executed, step.log_probs, step.values, np.full(N, rewards, np.float32), zeros,
               zeros, zeros, step.extras)
    ro.finish(algo.value(obs), obs)
    return ro


def _mean_action(algo, n: int = 256) -> float:
    obs = np.random.default_rng(9).normal(size=(n, 2)).astype(np.float32)
    return float(algo.act(obs, deterministic=True).actions.mean())


SMALL = dict(rollout_steps=T, minibatch_size=T * N, update_epochs=4, hidden=(16,), normalize_obs=False, ent_coef=0.0)


# ------------------------------------------------------------------------------------------ losses by hand
def test_gail_reward_sign_and_form():
    logits = torch.tensor([0.0, math.log(3.0), -math.log(3.0)])  # D = 0.5, 0.75, 0.25
    np.testing.assert_allclose(gail_reward(logits).numpy(), [math.log(2), -math.log(0.25), -math.log(0.75)],
                               rtol=1e-6)
    assert gail_reward(torch.tensor([2.0])) > gail_reward(torch.tensor([-2.0]))  # demo-like pays more


def test_discriminator_loss_labels_demos_one():
    d, a = torch.tensor([math.log(3.0)]), torch.tensor([-math.log(3.0)])  # D(demo) = 0.75, D(agent) = 0.25
    assert discriminator_loss(d, a).item() == pytest.approx(-math.log(0.75) - math.log(0.75), rel=1e-6)
    # Swapped labels would make a discriminator that is right worse than one that is wrong.
    assert discriminator_loss(d, a) < discriminator_loss(a, d)


def test_pofd_mixing_in_both_forms_and_the_decay():
    env, disc = torch.tensor([1.0, 0.0]), torch.tensor([2.0, 4.0])
    np.testing.assert_allclose(mix_rewards(env, disc, 0.25, "add").numpy(), [1.5, 1.0])
    np.testing.assert_allclose(mix_rewards(env, disc, 0.25, "convex").numpy(), [0.25 * 2 + 0.75, 1.0])
    c = POfDConfig(pofd_lambda=0.1, lambda_decay_steps=1000, lambda_min=0.02)
    assert [lambda_schedule(s, c) for s in (0, 500, 1000, 5000)] == pytest.approx([0.1, 0.06, 0.02, 0.02])
    assert lambda_schedule(10**6, POfDConfig(pofd_lambda=0.3)) == 0.3  # no decay by default


def test_logo_delta_schedule():
    c = LOGOConfig(delta_0=0.01, delta_decay=0.95, delta_warmup=3, delta_min=0.009)
    assert delta_update(0.01, 2, 5.0, [1.0, 2.0], c) == 0.01  # warm-up
    assert delta_update(0.01, 3, 5.0, [1.0, 2.0], c) == pytest.approx(0.0095)  # beat the recent mean
    assert delta_update(0.01, 3, 1.0, [1.0, 2.0], c) == 0.01  # did not
    assert delta_update(0.0094, 9, 5.0, [1.0], c) == 0.009  # floored
    assert delta_update(0.01, 9, float("nan"), [1.0], c) == 0.01  # no episode ended


def test_conjugate_gradient_solves_a_small_system():
    a = torch.tensor([[4.0, 1.0], [1.0, 3.0]])
    b = torch.tensor([1.0, 2.0])
    np.testing.assert_allclose(conjugate_gradient(lambda v: a @ v, b, 10).numpy(), np.linalg.solve(a, b), rtol=1e-5)


def test_trpo_step_meets_the_kl_bound_on_the_natural_gradient():
    """Loss -g.m, KL 0.5 m^T F m: the answer is m = sqrt(2 delta / g^T F^-1 g) F^-1 g."""
    g, fisher, delta = torch.tensor([2.0, 1.0]), torch.tensor([1.0, 4.0]), 0.01
    m = torch.nn.Parameter(torch.zeros(2))
    result = trpo_step([m], lambda: -(g * m).sum(), lambda: 0.5 * (fisher * m * m).sum(), delta, damping=1e-6)
    nat = g / fisher
    expected = nat * math.sqrt(2 * delta / float(g @ nat))
    assert result.accepted and result.step_fraction == 1.0
    np.testing.assert_allclose(m.detach().numpy(), expected.numpy(), rtol=1e-3)
    assert result.kl <= delta and result.improvement == pytest.approx(float(g @ expected), rel=1e-3)


def test_trpo_step_leaves_the_parameters_when_no_step_improves():
    m = torch.nn.Parameter(torch.zeros(1))
    # The loss's gradient says "go right", but the loss rises everywhere: the line search must give up.
    result = trpo_step([m], lambda: -m.sum() + 100 * m.abs().sum(), lambda: 0.5 * (m * m).sum(), 0.01)
    assert not result.accepted and m.item() == 0.0


# ------------------------------------------------------------------------------------------ wiring
def test_bc_recovers_the_demonstrators_actions():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(512, 2))
    box = BC(OBS, ACT, BCConfig(hidden=(32,), steps_per_update=200, learning_rate=3e-3),
             demos=_demos(obs, (0.5 * obs[:, :1]).astype(np.float32)), seed=0)
    disc = BC(OBS, DISCRETE, BCConfig(hidden=(32,), steps_per_update=200, learning_rate=3e-3),
              demos=_demos(obs, (obs[:, 0] > 0).astype(np.int64) * 2), seed=0)
    for _ in range(5):
        box_metrics, disc_metrics = box.update(None), disc.update(None)
    assert box_metrics["bc/action_error"] < 0.05
    assert disc_metrics["bc/action_error"] < 0.05
    test = rng.normal(size=(64, 2)).astype(np.float32)
    np.testing.assert_allclose(box.act(test, deterministic=True).actions[:, 0], 0.5 * test[:, 0], atol=0.15)
    assert np.mean(disc.act(test, deterministic=True).actions == (test[:, 0] > 0) * 2) > 0.9


def test_gail_moves_the_policy_toward_the_demos_with_zero_env_reward():
    torch.manual_seed(0)
    algo = GAIL(OBS, ACT, GAILConfig(**SMALL, disc_hidden=(16,), disc_steps=10, disc_batch_size=64,
                                     learning_rate=3e-3, disc_lr=3e-3), demos=_const_demos(0.8), seed=0)
    before = _mean_action(algo)
    for k in range(25):
        metrics = algo.update(_rollout(algo, rewards=0.0, seed=k))
    after = _mean_action(algo)
    assert abs(after - 0.8) < 0.5 * abs(before - 0.8), (before, after)
    assert metrics["disc/acc_demo"] > 0.5 and metrics["gail/reward_mean"] > 0


def test_pofd_with_lambda_zero_is_ppo_on_the_same_seed():
    core = dict(SMALL, update_epochs=2)

    def trained(make, updates: int = 3):
        torch.manual_seed(3)  # as the training loop seeds a run
        algo = make()
        for k in range(updates):
            algo.update(_rollout(algo, rewards=1.0, seed=k))
        return algo

    ppo = trained(lambda: PPO(OBS, ACT, PPOConfig(**core), seed=3))
    pofd = trained(lambda: POfD(OBS, ACT, POfDConfig(**core, pofd_lambda=0.0, disc_steps=3, disc_batch_size=32),
                                demos=_const_demos(), seed=3))
    for a, b in zip(ppo.actor.parameters(), pofd.actor.parameters(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # ... and with lambda > 0 the discriminator's reward changes the update.
    mixed = trained(lambda: POfD(OBS, ACT, POfDConfig(**core, pofd_lambda=0.5), demos=_const_demos(), seed=3), 1)
    ppo1 = trained(lambda: PPO(OBS, ACT, PPOConfig(**core), seed=3), 1)
    assert not torch.equal(mixed.actor.net[0].weight, ppo1.actor.net[0].weight)


def test_logo_guidance_moves_toward_the_demos_and_improvement_respects_its_bound():
    torch.manual_seed(0)
    # gamma = lambda = 0: each step's advantage is its own reward minus V(s) (random observations here
    # have no dynamics to credit).
    config = LOGOConfig(rollout_steps=T, hidden=(16,), normalize_obs=False, disc_hidden=(16,), disc_steps=10,
                        disc_lr=3e-3, delta_0=0.05, delta_warmup=10**6, gamma=0.0, gae_lambda=0.0)
    algo = LOGO(OBS, ACT, config, demos=_const_demos(0.5), seed=0)
    before = _mean_action(algo)
    for k in range(9):
        metrics = algo.update(_rollout(algo, rewards=0.0, seed=k))
        assert metrics["logo/improve_kl"] <= config.max_kl
        assert metrics["logo/guide_accepted"] == 1.0 and metrics["logo/guide_kl"] <= config.delta_0
    after = _mean_action(algo)
    assert after > before + 0.25, (before, after)
    # A sparse reward for actions below the mean: the improvement step takes it, within max_kl.
    ro = _rollout(algo, rewards=0.0, seed=99)
    ro.rewards.copy_(torch.as_tensor((ro.actions[..., 0].numpy() < after).astype(np.float32)))
    metrics = algo.update(ro)
    assert metrics["logo/improve_accepted"] == 1.0 and 0 < metrics["logo/improve_kl"] <= config.max_kl


def test_the_second_critic_bootstraps_from_the_true_final_observation():
    ro = Rollout(2, 1, (1,), (1,))
    zero = np.zeros(1, np.float32)
    ro.set_final_obs(np.array([0]), np.array([[5.0]], np.float32))
    ro.add(np.array([[1.0]]), zero, zero, zero, zero, zero, zero, np.ones(1), zero)  # truncated
    ro.add(np.array([[2.0]]), zero, zero, zero, zero, zero, zero, zero, zero)
    ro.finish(zero, np.array([[3.0]], np.float32))
    values = torch.tensor([[10.0], [20.0]])
    next_values = ro.next_values_of(values, lambda obs: np.asarray(obs)[:, 0] * 100)
    np.testing.assert_allclose(next_values.numpy(), [[500.0], [300.0]])  # V(final obs), V(last obs)


# ------------------------------------------------------------------------------------------ the learner core
@pytest.mark.parametrize("domain", sorted(SMOKE_DOMAIN_ARGS))
def test_every_learner_shares_the_core_on_every_domain(domain, smoke_demos):
    from hypo_bench.plan import make_plan

    env = {f"env.{k}": v for k, v in SMOKE_DOMAIN_ENV.get(domain, {}).items()}
    demos = (smoke_demos(domain) or [None, None])[1]
    configs = {algo: make_plan(domain, algo=algo, settings=env, demos=demos).ctx.algo_config
               for algo in ("ppo", "gail", "pofd", "logo", "hypo")}
    for key in (p.key for p in LEARNER_CORE):
        values = {algo: getattr(c, key) for algo, c in configs.items() if hasattr(c, key)}
        assert len(set(map(repr, values.values()))) == 1, (key, values)
    assert all(hasattr(configs["logo"], k) for k in ("gamma", "gae_lambda", "rollout_steps", "hidden"))
    # The dense expert keeps PPO's own defaults.
    expert = make_plan(domain, algo="ppo", settings={**env, "train.reward": "dense"}).ctx.algo_config
    assert expert.gamma == PPOConfig().gamma and expert.rollout_steps == PPOConfig().rollout_steps


def test_the_recipe_setting_chooses_between_the_learner_core_and_the_experts_recipe():
    # `--reward dense` alone trains the dense experts' recipe (PPO's own defaults, the expert's budget:
    # what the demo pipeline runs); `train.recipe=learner` keeps the sparse learners' core and budget with
    # the dense reward (the README's dense-core table), and `train.recipe=expert` drops the core on the
    # sparse reward. A recipe that were ignored, or a budget swapped by the reward alone, changes a value here.
    from hypo_bench.plan import make_plan

    def plan(**settings):
        return make_plan("mujoco", "hopper", "ppo", settings=settings)

    sparse, expert = plan(), plan(**{"train.reward": "dense"})
    core_dense = plan(**{"train.reward": "dense", "train.recipe": "learner"})
    expert_sparse = plan(**{"train.recipe": "expert"})
    defaults = PPOConfig()
    assert sparse.ctx.algo_config != defaults
    assert core_dense.ctx.algo_config == sparse.ctx.algo_config
    assert core_dense.train.total_steps == sparse.train.total_steps == 2_000_000
    assert core_dense.train.reward == "dense"
    assert expert.ctx.algo_config == expert_sparse.ctx.algo_config == defaults
    assert expert.train.total_steps == 1_000_000  # the dense expert's budget on MuJoCo
    assert expert_sparse.train.total_steps == sparse.train.total_steps  # the budget follows the reward's learners
    # An explicit budget wins over either recipe's.
    assert plan(**{"train.reward": "dense", "train.total_steps": "300"}).train.total_steps == 300


# ------------------------------------------------------------------------------------------ smoke, every domain
TINY_ALGO = {
    "ppo": ["--set", "rollout_steps=32", "--set", "minibatch_size=64", "--set", "update_epochs=1"],
    "hypo": ["--set", "rollout_steps=32", "--set", "minibatch_size=64", "--set", "update_epochs=1",
             "--set", "guider_pretrain_steps=10", "--set", "disc_steps=1", "--set", "guider_steps=1",
             "--set", "batch_size=32"],
    "gail": ["--set", "rollout_steps=32", "--set", "minibatch_size=64", "--set", "update_epochs=1",
             "--set", "disc_steps=1", "--set", "disc_batch_size=32"],
    "pofd": ["--set", "rollout_steps=32", "--set", "minibatch_size=64", "--set", "update_epochs=1",
             "--set", "disc_steps=1", "--set", "disc_batch_size=32", "--set", "mix=convex"],
    "logo": ["--set", "rollout_steps=32", "--set", "critic_iters=2", "--set", "cg_iters=2"],
    "bc": ["--set", "steps_per_update=10"],
}
@pytest.mark.parametrize("domain", sorted(SMOKE_DOMAIN_ARGS))
@pytest.mark.parametrize("algo", sorted(TINY_ALGO))
def test_every_algorithm_runs_on_every_domain_through_the_cli(tmp_path, algo, domain, smoke_demos):
    import json

    from hypo_bench import run as run_cli
    from hypo_bench.policies import load_policy

    steps = "20" if algo == "bc" else "128"
    code = run_cli.main(["--domain", domain, "--algo", algo, "--steps", steps, "--num-envs", "2",
                         "--set", "train.eval_episodes=1", "--set", "train.tensorboard=false", "--no-progress",
                         *TINY_ALGO[algo], *SMOKE_DOMAIN_ARGS[domain], *smoke_demos(domain),
                         "--out", str(tmp_path)])
    assert code == 0
    (run_dir,) = tmp_path.iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algo"] == algo and summary["total_steps"] == int(steps)
    assert summary["references"]["demo_normalized"] is not None  # the Demo line of the curve
    header = (run_dir / "metrics.csv").read_text().splitlines()[0]
    if algo in ("gail", "pofd", "logo", "hypo"):
        assert "disc/acc_demo" in header and "disc/acc_agent" in header
    # The exported policy loads without the algorithm's demos and acts on the task's observations.
    import hypo_bench

    policy = load_policy(run_dir / "checkpoints" / "last.pt")
    env = hypo_bench.make(domain, **SMOKE_DOMAIN_ENV.get(domain, {}))
    obs, _ = env.reset(seed=0)
    env.close()
    action = policy.act(np.asarray(obs, np.float32)[None], deterministic=True).actions
    assert env.action_space.contains(np.asarray(action[0], dtype=env.action_space.dtype)) or domain == "mujoco"
