"""The MuJoCo vector env against Gymnasium's SyncVectorEnv of the single sparse env: equal step for step, bit
for bit (observations, rewards, both flags, every info key with its dtype and mask), through terminations,
truncations, clipped actions and resumes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from domains.base import DomainError
from domains.mujoco import DOMAIN, make_sparse_env
from domains.mujoco_vector import SparseLocomotionVectorEnv
from hypo_bench.testing import assert_same_output, check_vector_env


def sync_envs(task: str, n: int, **config) -> gym.vector.SyncVectorEnv:
    kwargs = {**DOMAIN.task(task).kwargs, **config}
    return gym.vector.SyncVectorEnv([lambda: make_sparse_env(**kwargs) for _ in range(n)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def native_envs(task: str, n: int, **config) -> SparseLocomotionVectorEnv:
    return SparseLocomotionVectorEnv(n, **{**DOMAIN.task(task).kwargs, **config})


def actions_for(space: gym.spaces.Box, rng: np.random.Generator, n: int, step: int) -> np.ndarray:
    """Mostly uniform in the bounds; every 7th step one env's action out of range and another's NaN."""
    low, high = space.low, space.high
    actions = rng.uniform(low, high, size=(n, *space.shape)).astype(space.dtype)
    if step % 7 == 3:
        actions[0] *= 3
        actions[-1, 0] = np.nan
    return actions


def run_both(task: str, n: int, steps: int, seed: int, **config):
    sync, native = sync_envs(task, n, **config), native_envs(task, n, **config)
    rng = np.random.default_rng(seed)
    out_sync, out_native = sync.reset(seed=seed), native.reset(seed=seed)
    assert_same_output(out_sync, out_native, "reset")
    ends = [0, 0]
    native.paid = 0.0
    for step in range(steps):
        actions = actions_for(sync.single_action_space, rng, n, step)
        out_sync, out_native = sync.step(actions.copy()), native.step(actions.copy())
        assert_same_output(out_sync, out_native, f"step {step}")
        native.paid += float(out_native[1].sum())
        ends[0] += int(out_sync[2].sum())
        ends[1] += int(out_sync[3].sum())
    return sync, native, ends


@pytest.mark.parametrize(("task", "time_limit"), [("hopper", 25), ("walker2d", 15), ("halfcheetah", 40), ("ant", 40)])
def test_equal_to_sync_vector_env_step_for_step(task, time_limit):
    # A short time limit so that truncations happen beside the terminations.
    sync, native, (terminations, truncations) = run_both(task, n=3, steps=160, seed=11, max_episode_steps=time_limit)
    assert truncations > 0
    assert terminations > 0 or task == "halfcheetah"  # it cannot fall
    sync.close()
    native.close()


@pytest.mark.parametrize("config", [{"sparse_mode": "indicator", "indicator_threshold": 0.05},
                                    {"level_size": 0.01}, {"reward": "dense"}],
                         ids=["indicator", "small-levels", "dense"])
def test_equal_in_every_reward_setting(config):
    # HalfCheetah: random actions move it tens of centimetres, so small levels and the indicator pay.
    sync, native, _ = run_both("halfcheetah", n=2, steps=120, seed=3, max_episode_steps=30, **config)
    assert native.paid != 0


def test_ant_with_contact_forces_in_the_observation():
    run_both("ant", n=2, steps=60, seed=5, max_episode_steps=25, v5_kwargs={"include_cfrc_ext_in_observation": True})


def test_a_reset_without_a_seed_continues_each_envs_stream():
    sync, native = sync_envs("hopper", 2), native_envs("hopper", 2)
    assert_same_output(sync.reset(seed=[4, 7]), native.reset(seed=[4, 7]), "seeded")
    assert_same_output(sync.reset(seed=[None, 9]), native.reset(seed=[None, 9]), "env 0 unseeded")
    assert_same_output(sync.reset(), native.reset(), "both unseeded")


@pytest.mark.parametrize("task", ["walker2d", "ant"])  # Ant: its lagging body position is part of the state
def test_sim_states_are_the_single_envs_and_resume_exactly(task):
    """Saved mid-episode on the sync envs, put back on the vector env (and the reverse): the same steps on."""
    n, seed = 3, 21
    sync, native = sync_envs(task, n, max_episode_steps=30), native_envs(task, n, max_episode_steps=30)
    sync.reset(seed=seed)
    native.reset(seed=seed)
    rng = np.random.default_rng(0)
    for step in range(45):
        a = actions_for(sync.single_action_space, rng, n, step)
        sync.step(a)
        native.step(a)
    states = [env.unwrapped.get_sim_state() for env in sync.envs]
    assert_same_output(states, native.get_sim_states(), "states")
    fresh = native_envs(task, n, max_episode_steps=30)
    fresh.reset(seed=999)
    fresh.set_sim_states(states)
    back = sync_envs(task, n, max_episode_steps=30)
    back.reset(seed=999)
    for env, state in zip(back.envs, native.get_sim_states(), strict=True):
        env.unwrapped.set_sim_state(state)
    for step in range(60):
        a = actions_for(sync.single_action_space, rng, n, step)
        expected = sync.step(a.copy())
        assert_same_output(expected, fresh.step(a.copy()), f"resumed native, step {step}")
        assert_same_output(expected, back.step(a.copy()), f"resumed sync, step {step}")


def test_refusals_are_one_domain_error():
    native = native_envs("hopper", 2)
    with pytest.raises(gym.error.ResetNeeded):  # as SyncVectorEnv's single envs
        native.step(np.zeros((2, 3), dtype=np.float32))
    native.reset(seed=0)
    with pytest.raises(DomainError, match="holds 3 actions, not 2"):
        native.step(np.zeros((3, 3), dtype=np.float32))
    with pytest.raises(DomainError, match="shape"):
        native.step(np.zeros((2, 4), dtype=np.float32))
    with pytest.raises(DomainError, match="not an array of real numbers"):
        native.step([["a", "b", "c"], [0, 0, 0]])
    with pytest.raises(DomainError, match="simulator state of 2 numbers"):
        native.set_sim_states([{"physics": np.zeros(2)}] * 2)
    with pytest.raises(DomainError, match="SyncVectorEnv"):
        native_envs("hopper", 2, full_info=True)
    with pytest.raises(DomainError, match="unknown mujoco task"):
        SparseLocomotionVectorEnv(2, task="swimmer")


def test_gymnasium_makes_it_without_the_harness():
    import domains.mujoco as mujoco_domain

    mujoco_domain.DOMAIN.task("hopper").register()
    envs = gym.make_vec("hypo_bench/Hopper-v0", 4, vectorization_mode="vector_entry_point", level_size=1.0)
    assert isinstance(envs, SparseLocomotionVectorEnv) and envs.num_envs == 4 and envs.level_size == 1.0
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 11)


def test_the_conformance_check_finds_a_vector_env_that_differs(monkeypatch):
    """check_vector_env (what check_domain runs on a task with a vector env) fails on one wrong number."""
    check_vector_env(DOMAIN.task("hopper"), steps=60)
    original = SparseLocomotionVectorEnv.step

    def off_by_one_ulp(self, actions):
        obs, rewards, terminated, truncated, infos = original(self, actions)
        return obs, np.nextafter(rewards, np.inf), terminated, truncated, infos

    monkeypatch.setattr(SparseLocomotionVectorEnv, "step", off_by_one_ulp)
    with pytest.raises(AssertionError, match="step 0"):
        check_vector_env(DOMAIN.task("hopper"), steps=60)


@pytest.mark.parametrize("policy_file", ["partial_expert.pt", "expert.pt"])
def test_evaluation_on_the_vector_env_gives_the_single_envs_episodes(policy_file):
    """The shipped policies (episodes of many lengths: the envs that end first step idle) and a random policy
    (its draws depend on the batches it is given): every episode's returns, length and success to the bit."""
    from hypo_bench.evaluation import random_policy, run_episodes
    from hypo_bench.policies import greedy, load_policy
    from hypo_bench.registry import DATA_DIR

    task = DOMAIN.task("hopper")
    policy = greedy(load_policy(DATA_DIR / "mujoco" / "hopper" / policy_file))
    singles = [task.make(reward="dense") for _ in range(6)]
    expected = run_episodes(singles, policy, seed=40)
    assert len(set(expected.lengths)) > 1 or policy_file == "expert.pt"
    got = run_episodes(task.make_vector(6, reward="dense"), policy, seed=40)
    assert got == expected
    space = task.make().action_space
    expected = run_episodes(singles, random_policy(space, 3), seed=7)
    assert len(set(expected.lengths)) > 1
    assert run_episodes(task.make_vector(6, reward="dense"), random_policy(space, 3), seed=7) == expected


def test_physics_on_two_threads_gives_the_same_numbers():
    # Ant: the contact forces are computed on the worker threads too.
    sync, native = sync_envs("ant", 4, max_episode_steps=25), native_envs("ant", 4, max_episode_steps=25, threads=2)
    rng = np.random.default_rng(2)
    assert_same_output(sync.reset(seed=1), native.reset(seed=1), "reset")
    for step in range(60):
        actions = actions_for(sync.single_action_space, rng, 4, step)
        assert_same_output(sync.step(actions.copy()), native.step(actions.copy()), f"step {step}")
    native.close()
    assert native._pool is not None and native._pool._shutdown
