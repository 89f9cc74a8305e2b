"""The sparse MuJoCo domain: both sparse modes, the info contract, Gymnasium conformance."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hypo_bench  # noqa: F401  (registers the hypo_bench/ namespace)
from domains.base import DomainError
from domains.mujoco import DOMAIN
from hypo_bench.testing import check_sim_state_hooks, check_task


def _place(env, dx: float) -> None:
    """Put the robot dx metres forward of its reset position, standing still."""
    base = env.unwrapped
    qpos = base.data.qpos.copy()
    qvel = np.zeros_like(base.data.qvel)
    qpos[0] = base._x0 + dx
    base.set_state(qpos, qvel)


def _step_at(env, dx: float):
    _place(env, dx)
    return env.step(np.zeros(env.action_space.shape, np.float32))


def test_levels_pay_once_per_level_and_reset_on_reset():
    env = gym.make("hypo_bench/Hopper-v0", reward="sparse")
    env.reset(seed=0)
    assert _step_at(env, 1.0)[1] == 0.0           # level 0
    assert _step_at(env, 2.5)[1] == 1.0           # level 1, first time
    assert _step_at(env, 2.7)[1] == 0.0           # still level 1
    assert _step_at(env, 1.0)[1] == 0.0           # back to level 0: nothing
    assert _step_at(env, 3.0)[1] == 0.0           # level 1 again: paid already
    _, r, _, _, info = _step_at(env, 6.3)         # jumps to level 3: levels 2 and 3 pay
    assert r == 2.0 and info["max_level"] == 3 and info["sparse_reward"] == 2.0
    assert info["x_progress"] == pytest.approx(6.3, abs=0.05)
    env.reset(seed=1)
    assert _step_at(env, 2.5)[1] == 1.0           # re-armed by reset


def test_indicator_pays_every_step_past_the_threshold():
    env = gym.make("hypo_bench/Hopper-v0", reward="sparse", sparse_mode="indicator")
    env.reset(seed=0)
    assert _step_at(env, 1.5)[1] == 0.0
    assert [_step_at(env, 2.5)[1] for _ in range(3)] == [1.0, 1.0, 1.0]
    cheetah = gym.make("hypo_bench/HalfCheetah-v0", reward="sparse", sparse_mode="indicator")
    cheetah.reset(seed=0)
    assert _step_at(cheetah, 10.0)[1] == 0.0     # HalfCheetah's threshold is 20 m
    assert _step_at(cheetah, 20.5)[1] == 1.0


def test_dense_reward_is_the_v5_reward_and_info_has_both():
    ours = gym.make("hypo_bench/Hopper-v0", reward="dense")
    ref = gym.make("Hopper-v5")
    o1, _ = ours.reset(seed=3)
    o2, _ = ref.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        s1 = ours.step(a)
        s2 = ref.step(a)
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1] == pytest.approx(s2[1]) and s1[4]["dense_reward"] == pytest.approx(s2[1])
        assert "sparse_reward" in s1[4] and "x_progress" in s1[4]
        assert s1[2] == s2[2]
        if s1[2]:
            assert isinstance(s1[4]["is_success"], bool)
            break


def test_time_limit_truncates_at_1000_with_success_flag():
    env = gym.make("hypo_bench/HalfCheetah-v0", reward="sparse")
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(6, np.float32))
        steps += 1
        assert not term
        if trunc:
            break
    assert steps == 1000 and info["is_success"] is False


def test_bad_config_is_rejected():
    with pytest.raises(DomainError, match="sparse_mode"):
        gym.make("hypo_bench/Hopper-v0", sparse_mode="nope")
    with pytest.raises(DomainError, match="reward"):
        gym.make("hypo_bench/Hopper-v0", reward="shaped")
    with pytest.raises(DomainError, match="unknown task"):
        DOMAIN.task("humanoid")


@pytest.mark.parametrize("task", sorted(DOMAIN.tasks))
def test_conformance_both_reward_settings(task):
    # Gymnasium's check_env on env.unwrapped (render check skipped: headless), plus the contract.
    check_task(DOMAIN, task, steps=200)


def test_public_api():
    env = hypo_bench.make("mujoco", reward="dense")
    assert env.unwrapped.reward_setting == "dense" and env.spec.id == "hypo_bench/Hopper-v0"
    assert "mujoco" in hypo_bench.domains()
    assert {"ppo", "hypo"} <= set(hypo_bench.algorithms())


def test_v5_info_keys_only_on_request():
    import hypo_bench

    lean = hypo_bench.make("mujoco", "hopper")
    lean.reset(seed=0)
    info = lean.step(lean.action_space.sample())[4]
    assert set(info) >= {"x_progress", "sparse_reward", "dense_reward"} and "x_velocity" not in info
    full = hypo_bench.make("mujoco", "hopper", full_info=True)
    full.reset(seed=0)
    assert "x_velocity" in full.step(full.action_space.sample())[4]


def test_halfcheetah_levels_are_20_m_and_the_others_2_m():
    """HalfCheetah's default levels are 20 m (shorter ones are not sparse for a robot that cannot fall)."""
    cheetah = gym.make("hypo_bench/HalfCheetah-v0", reward="sparse")
    cheetah.reset(seed=0)
    assert _step_at(cheetah, 12.0)[1] == 0.0     # a 2 m level would have paid 6 here, a 10 m one 1
    assert _step_at(cheetah, 20.5)[1] == 1.0
    assert _step_at(cheetah, 39.0)[1] == 0.0
    assert _step_at(cheetah, 41.0)[1] == 1.0
    for name in ("hopper", "walker2d", "ant"):
        assert DOMAIN.tasks[name].config().level_size == 2.0, name
    # a user's level size still wins
    assert gym.make("hypo_bench/HalfCheetah-v0", level_size=2.0).unwrapped.level_size == 2.0


def test_ant_observes_no_contact_forces_unless_asked():
    assert gym.make("hypo_bench/Ant-v0").observation_space.shape == (27,)
    asked = gym.make("hypo_bench/Ant-v0", v5_kwargs={"include_cfrc_ext_in_observation": True})
    assert asked.observation_space.shape == (105,)


def test_hypo_uses_the_non_negative_pu_loss_on_mujoco_only():
    """MuJoCo's HYPO default is the nnPU discriminator loss; football and the UAV keep the plain one,
    and a user's setting still wins."""
    from hypo_bench.plan import make_plan

    for task in DOMAIN.tasks:
        assert make_plan("mujoco", task, "hypo").ctx.algo_config.nnpu is True, task
    assert make_plan("mujoco", "hopper", "hypo", settings={"nnpu": "false"}).ctx.algo_config.nnpu is False
    assert make_plan("football", None, "hypo").ctx.algo_config.nnpu is False
    assert make_plan("uav", None, "hypo").ctx.algo_config.nnpu is False


@pytest.mark.parametrize("task", sorted(DOMAIN.tasks))
def test_a_restored_sim_state_continues_the_same_episodes(task):
    """A restored state, mid-episode with a level reached, gives the same steps, rewards, progress and
    next episodes' starts: what makes a resumed training the uninterrupted one."""
    original, fresh = DOMAIN.make(task), DOMAIN.make(task)
    original.reset(seed=3)
    fresh.reset(seed=99)
    rng = np.random.default_rng(0)
    for _ in range(137):
        original.step(rng.uniform(-1, 1, original.action_space.shape))
    _step_at(original, 1.25 * original.unwrapped.level_size)  # a level reached, which must not pay again
    assert original.unwrapped._max_level == 1
    ended = check_sim_state_hooks(original, fresh, lambda env: rng.uniform(-1, 1, env.action_space.shape),
                                  info_keys=("dense_reward", "x_progress"))
    assert ended >= 1, "no episode ended: the reset RNG went untested"


def test_a_sim_state_of_another_model_is_refused():
    with pytest.raises(DomainError, match="does not fit"):
        DOMAIN.make("ant").unwrapped.set_sim_state(DOMAIN.make("hopper").unwrapped.get_sim_state())


def test_check_task_runs_the_state_hooks_and_wants_both(monkeypatch):
    """``check_task`` restores a random-action state for any env with the hooks, and refuses half of them
    (with one hook only, the harness would silently reseed at every resume)."""
    from domains.mujoco import SparseLocomotionEnv

    monkeypatch.setattr(SparseLocomotionEnv, "set_sim_state", lambda self, state: None)
    with pytest.raises(AssertionError, match="restored env differs"):
        check_task(DOMAIN, "hopper", steps=200)
    monkeypatch.delattr(SparseLocomotionEnv, "set_sim_state")
    with pytest.raises(AssertionError, match="both of"):
        check_task(DOMAIN, "hopper", steps=200)
