"""The algorithm contract and the pieces of ``agents`` every algorithm shares: the harness's contract
(``agents.base``) holds none of the PPO core's hooks; the core calls its hooks in its one update
pipeline; acting is one implementation for PPO, BC, LOGO and HYPO; demos reach every learner in one
form; HYPO trains its agent with the optimizer the PPO core built."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import agents.hypo
import agents.ppo
from agents.acting import ActorAlgorithm
from agents.base import Algorithm, AlgorithmError
from agents.bc import BC, BCConfig
from agents.gail import GAIL, GAILConfig
from agents.hypo import HYPO, HYPOConfig
from agents.logo import LOGO, LOGOConfig
from agents.pofd import POfD, POfDConfig
from agents.ppo import PPO, PPOConfig, PPOHooks
from agents.rollout import Demonstrations, Rollout, compute_gae

OBS = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
BOX = gym.spaces.Box(-1, 1, (1,), np.float32)
DISCRETE = gym.spaces.Discrete(3)
T, N = 8, 2
NETS = dict(hidden=(8,), normalize_obs=True)


def _demos(n: int = 64, space: gym.Space = BOX, obs_shape: tuple[int, ...] = (2,)) -> Demonstrations:
    rng = np.random.default_rng(0)
    if isinstance(space, gym.spaces.Discrete):
        actions = rng.integers(0, space.n, n).astype(np.int64)
    else:
        actions = rng.uniform(-1, 1, (n, *space.shape)).astype(np.float32)
    starts = np.zeros(n, bool)
    starts[0] = True
    return Demonstrations(rng.normal(size=(n, *obs_shape)).astype(np.float32), actions, starts)


def _rollout(algo: Algorithm, seed: int = 1) -> Rollout:
    """A rollout as the training loop fills it (``act`` per step, extras included)."""
    rng = np.random.default_rng(seed)
    ro = Rollout(T, N, (2,), algo.action_space.shape)
    zeros = np.zeros(N, np.float32)
    for _ in range(T):
        obs = rng.normal(size=(N, 2)).astype(np.float32)
        step = algo.act(obs)
        ro.add(obs, step.actions, np.clip(step.actions, -1, 1), step.log_probs, step.values,
               rng.normal(size=N).astype(np.float32), zeros, zeros, zeros, step.extras)
    ro.finish(algo.value(obs), obs)
    return ro


# ------------------------------------------------------------------------------------------ the contract
PPO_CORE_ONLY = ("update_rewards", "extra_updates", "extra_loss", "act_extras", "acting_copies", "refresh_acting")


def test_the_harness_contract_holds_no_ppo_core_hooks():
    for name in PPO_CORE_ONLY:
        assert not hasattr(Algorithm, name), f"agents.base.Algorithm declares {name}, which only the PPO core calls"
    assert {"update_rewards", "extra_updates", "extra_loss"} <= set(vars(PPOHooks))
    assert issubclass(PPO, PPOHooks) and issubclass(PPO, ActorAlgorithm)


class _Recording(PPO):
    """PPO with every hook overridden to record when the core calls it."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls: list[str] = []

    def act_extras(self, x):
        return {"marker": np.full(len(x), 3.0, np.float32)}

    def extra_updates(self, rollout):
        self.calls.append("extra_updates")
        return {"hook/updates": 1.0}

    def update_rewards(self, rollout):
        self.calls.append("update_rewards")
        return torch.zeros_like(rollout.rewards), {"hook/rewards": 3.0}

    def extra_loss(self, batch, dist):
        self.calls.append("extra_loss")
        assert torch.all(batch["marker"] == 3.0)  # the act extra comes back by name in the minibatch
        return 0.0 * dist.mean.sum(), {"hook/loss": 2.0}


def test_ppo_calls_its_hooks_in_its_update_pipeline():
    algo = _Recording(OBS, BOX, PPOConfig(rollout_steps=T, minibatch_size=4, update_epochs=2, **NETS))
    ro = _rollout(algo)
    assert "marker" in ro.extras
    metrics = algo.update(ro)
    minibatches = 2 * (T * N // 4)
    assert algo.calls == ["extra_updates", "update_rewards"] + ["extra_loss"] * minibatches
    assert metrics["hook/updates"] == 1.0 and metrics["hook/rewards"] == 3.0 and metrics["hook/loss"] == 2.0
    # update_rewards is the reward GAE sees: the hook's zeros, not the rollout's rewards.
    c = algo.config
    batch = algo.prepare_batch(ro, algo.update_rewards(ro)[0])
    hooked, _ = compute_gae(torch.zeros_like(ro.rewards), ro.values, ro.next_values, ro.terminated, ro.ended,
                            c.gamma, c.gae_lambda)
    env, _ = compute_gae(ro.rewards, ro.values, ro.next_values, ro.terminated, ro.ended, c.gamma, c.gae_lambda)
    assert torch.allclose(batch["advantages"], hooked.reshape(-1))
    assert not torch.allclose(batch["advantages"], env.reshape(-1))


# ------------------------------------------------------------------------------------------ acting, once
def _same_policy(algos: list[ActorAlgorithm]) -> None:
    """Give every algorithm the first one's actor, normalizer and acting RNG."""
    first = algos[0]
    first.obs_normalizer.update(np.random.default_rng(5).normal(3.0, 2.0, (50, 2)))
    for other in algos[1:]:
        other.actor.load_state_dict(first.actor.state_dict())
        other.obs_normalizer.load_state_dict(first.obs_normalizer.state_dict())
        other.act_rng = np.random.default_rng(11)
        other.refresh_acting()
    first.act_rng = np.random.default_rng(11)
    first.refresh_acting()


@pytest.mark.parametrize("space", [BOX, DISCRETE], ids=["box", "discrete"])
def test_every_algorithm_acts_through_the_one_acting_implementation(space):
    demos = _demos(space=space)
    algos = [
        PPO(OBS, space, PPOConfig(**NETS)),
        BC(OBS, space, BCConfig(**NETS), demos=demos),
        LOGO(OBS, space, LOGOConfig(**NETS), demos=demos),
        HYPO(OBS, space, HYPOConfig(**NETS, guider_pretrain_steps=0), demos=demos),
    ]
    _same_policy(algos)
    obs = np.random.default_rng(2).normal(3.0, 2.0, (6, 2)).astype(np.float32)
    steps = [algo.act(obs) for algo in algos]
    with torch.no_grad():
        dist = algos[0].actor(algos[0].obs_normalizer(torch.as_tensor(obs)))
    for algo, step in zip(algos, steps, strict=True):
        np.testing.assert_array_equal(step.actions, steps[0].actions)  # same nets, same RNG: same samples
        with torch.no_grad():
            log_probs = dist.log_prob(torch.as_tensor(step.actions)).numpy()
        np.testing.assert_allclose(step.log_probs, log_probs, atol=1e-5)
        if algo.online:
            with torch.no_grad():
                values = algo.critic(algo.obs_normalizer(torch.as_tensor(obs))).numpy()
            np.testing.assert_allclose(step.values, values, atol=1e-5)
            np.testing.assert_allclose(algo.value(obs), values, atol=1e-5)
        else:
            assert step.values is None
            with pytest.raises(AlgorithmError, match="no value function"):
                algo.value(obs)
        greedy = algo.act(obs, deterministic=True)
        np.testing.assert_array_equal(greedy.actions, algos[0].act(obs, deterministic=True).actions)
        assert greedy.values is None and greedy.extras == {}
    assert steps[0].extras == {} and steps[1].extras == {}
    with torch.no_grad():
        demo_values = algos[2].critic_demo(algos[2].obs_normalizer(torch.as_tensor(obs))).numpy()
    np.testing.assert_allclose(steps[2].extras["value_demo"], demo_values, atol=1e-5)
    assert {k for k in steps[3].extras} == {f"guider_{k}" for k in algos[3].guider(torch.zeros(1, 2)).params()}


@pytest.mark.parametrize("space", [BOX, DISCRETE], ids=["box", "discrete"])
def test_every_exported_policy_acts_as_the_algorithm_did(space):
    demos = _demos(space=space)
    obs = np.random.default_rng(3).normal(3.0, 2.0, (6, 2)).astype(np.float32)
    for algo in (PPO(OBS, space, PPOConfig(**NETS, tanh_mean=True)), BC(OBS, space, BCConfig(**NETS), demos=demos),
                 LOGO(OBS, space, LOGOConfig(**NETS)), GAIL(OBS, space, GAILConfig(**NETS), demos=demos),
                 HYPO(OBS, space, HYPOConfig(**NETS, guider_pretrain_steps=5, batch_size=8), demos=demos)):
        algo.update_obs_normalizer(obs * 2)
        policy = type(algo).load_policy(algo.export_policy(), OBS, space)  # no demos needed
        np.testing.assert_array_equal(policy.act(obs, deterministic=True).actions,
                                      algo.act(obs, deterministic=True).actions)


# ------------------------------------------------------------------------------------------ demos, one form
def test_demonstrations_become_the_tensors_every_learner_samples():
    demos = _demos(5, obs_shape=(2, 3))
    obs, actions = demos.tensors(6)
    assert obs.shape == (5, 6) and obs.dtype == torch.float32 and actions.dtype == torch.float32
    np.testing.assert_array_equal(obs.numpy(), demos.observations.reshape(5, 6))
    np.testing.assert_array_equal(actions.numpy(), demos.actions)
    with pytest.raises(ValueError, match="6 dims, the env 4"):
        demos.tensors(4)
    with pytest.raises(ValueError, match="empty"):
        Demonstrations(np.zeros((0, 2), np.float32), np.zeros((0, 1), np.float32), np.zeros(0, bool)).tensors(2)


DEMO_LEARNERS = [
    (BC, BCConfig(**NETS)), (GAIL, GAILConfig(**NETS)), (POfD, POfDConfig(**NETS)),
    (HYPO, HYPOConfig(**NETS, guider_pretrain_steps=0)), (LOGO, LOGOConfig(**NETS)),
]


@pytest.mark.parametrize(("cls", "config"), DEMO_LEARNERS, ids=[c.name for c, _ in DEMO_LEARNERS])
def test_every_learner_from_demos_holds_them_in_one_form_and_refuses_bad_ones(cls, config):
    assert cls.uses_demos
    demos = _demos()
    algo = cls(OBS, BOX, config, demos=demos)
    reference, reference_actions = demos.tensors(2)
    assert torch.equal(algo.demo_obs, reference) and torch.equal(algo.demo_actions, reference_actions)
    with pytest.raises(AlgorithmError, match="dims, the env 2"):
        cls(OBS, BOX, config, demos=_demos(obs_shape=(3,)))
    # Without demos: the learners that can be loaded as a policy (BC, LOGO) refuse to train, the others to exist.
    try:
        bare = cls(OBS, BOX, config, demos=None)
    except AlgorithmError as exc:
        assert "needs demonstrations" in str(exc)
        return
    with pytest.raises(AlgorithmError, match="needs demonstrations"):
        bare.update(_rollout(bare) if bare.online else None)


# ------------------------------------------------------------------------------------------ HYPO's optimizer
def test_hypo_trains_its_agent_with_the_optimizer_ppo_built(monkeypatch):
    built: list[list[int]] = []
    original = agents.ppo.FlatAdam

    class Counting(original):
        def __init__(self, params, *args, **kwargs):
            params = list(params)
            built.append([id(p) for p in params])
            super().__init__(params, *args, **kwargs)

    monkeypatch.setattr(agents.ppo, "FlatAdam", Counting)
    monkeypatch.setattr(agents.hypo, "FlatAdam", Counting)
    algo = HYPO(OBS, BOX, HYPOConfig(**NETS, guider_pretrain_steps=20, batch_size=16), demos=_demos())
    actor_ids = {id(p) for p in algo.actor.parameters()}
    assert sum(bool(actor_ids & set(ids)) for ids in built) == 1  # one optimizer over the agent's actor
    assert algo.optimizer.params == list(algo.actor.parameters()) + list(algo.critic.parameters())
    # The agent starts from the guider, and its parameters are the optimizer's buffer (a step moves them).
    for name, p in algo.actor.named_parameters():
        if name != "log_std":
            assert torch.equal(p, dict(algo.guider.named_parameters())[name])
    assert torch.all(algo.actor.log_std == -0.5)
    before = [p.detach().clone() for p in algo.actor.parameters()]
    algo.optimizer.flat_grad.fill_(1.0)
    algo.optimizer.step()
    assert all(not torch.equal(b, p) for b, p in zip(before, algo.actor.parameters(), strict=True))
