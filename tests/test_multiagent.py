"""Multi-agent football (issue 35): the tasks, the could-act flags, the joint env the loop runs, MAPPO's math."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import TINY, only_run_dir, run_cli

from agents.base import AgentLayout, AlgorithmError
from agents.mappo import MAPPO
from agents.ppo import PPOConfig
from agents.rollout import Rollout
from domains.base import DomainError
from domains.football import DOMAIN, parallel_env
from domains.football import sim as S
from hypo_bench.multiagent import JointEnv, ResumableJointEnv, make_task_env

FROZEN = dict(defender_speed=0.0, keeper_speed=0.0, tackle_prob=0.0)
MA_TASKS = ("breakthrough-ma", "3v1-ma")


# ----------------------------------------------------------------------------- the tasks
@pytest.mark.parametrize("name", MA_TASKS)
def test_the_attackers_are_the_agents_and_the_keeper_is_scripted(name):
    task = DOMAIN.task(name)
    assert task.multi_agent
    env = task.make_parallel()
    assert env.possible_agents == ["player_1", "player_2", "player_3"]
    obs, _ = env.reset(seed=0)
    for agent, i in zip(env.possible_agents, (1, 2, 3), strict=True):
        assert obs[agent][S.OBS_ACTIVE + i] == 1.0 and obs[agent][S.OBS_ACTIVE:S.OBS_ACTIVE + 11].sum() == 1
    with pytest.raises(DomainError, match="make_parallel"):
        task.make()
    with pytest.raises(DomainError, match="single-agent"):
        DOMAIN.task(name.removesuffix("-ma")).make_parallel()


def test_the_multi_agent_tasks_are_the_single_agent_tasks_layouts():
    # catches: a multi-agent task whose scenario knobs drifted from its single-agent twin's
    for name in MA_TASKS:
        single, multi = DOMAIN.task(name.removesuffix("-ma")), DOMAIN.task(name)
        assert {k: v for k, v in multi.kwargs.items() if k != "agent_players"} == dict(single.kwargs)


@pytest.mark.parametrize("players", [(), (1, 1), (4,), (-1,), (True,), (1.0,)])
def test_agent_players_must_name_distinct_left_players(players):
    with pytest.raises(DomainError, match="agent_players"):
        parallel_env("3v1", agent_players=players)
    assert parallel_env("3v1", agent_players=[3, 1]).possible_agents == ["player_3", "player_1"]  # JSON's list


def test_the_multi_agent_tasks_on_the_grf_backend_are_refused_in_one_line():
    # the engine's parallel view drives every left player; a choice of agents there is not built
    with pytest.raises(DomainError, match="agent_players is the stand-in's"):
        DOMAIN.task("3v1-ma").make_parallel(backend="grf")


def test_any_choice_of_players_and_a_missing_agent_plays_the_script():
    env = parallel_env("3v1", agent_players=(0, 2), **FROZEN)
    assert env.possible_agents == ["player_0", "player_2"]
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"player_0": S.IDLE})  # player_2 missing: scripted
    assert infos["player_0"]["could_act"] and not infos["player_2"]["could_act"]


# ----------------------------------------------------------------------------- could_act, by hand
def test_the_wait_after_the_reset_is_marked():
    env = parallel_env("3v1", agent_players=(1, 2, 3), start_loose=2, **FROZEN)
    env.reset(seed=0)
    flags = []
    for _ in range(3):
        _, _, _, _, infos = env.step({a: S.RIGHT for a in env.agents})
        flags.append([infos[a]["could_act"] for a in env.possible_agents])
    assert flags == [[False] * 3, [False] * 3, [True] * 3]


def test_a_slide_is_an_action_and_the_steps_down_after_it_are_not():
    env = parallel_env("3v1", agent_players=(1, 2, 3), **FROZEN)
    env.reset(seed=0)
    flags = []
    for t in range(S.SLIDE_STEPS + 1):
        actions = {"player_1": S.IDLE, "player_2": S.SLIDING if t == 0 else S.RIGHT, "player_3": S.IDLE}
        _, _, terms, truncs, infos = env.step(actions)
        assert not (terms["player_1"] or truncs["player_1"])
        flags.append(infos["player_2"]["could_act"])
    # pressed at step 1 (an action); down for the next SLIDE_STEPS - 1 steps; free again after
    assert flags == [True] + [False] * (S.SLIDE_STEPS - 1) + [True]


def test_running_onto_a_pass_in_flight_is_marked_until_the_ball_is_received():
    env = parallel_env("3v1", agent_players=(1, 2, 3), **FROZEN)
    env.reset(seed=0)
    sim = env.sim
    _, _, _, _, infos = env.step({"player_1": S.TOP_RIGHT, "player_2": S.IDLE, "player_3": S.IDLE})
    _, _, _, _, infos = env.step({"player_1": S.SHORT_PASS, "player_2": S.IDLE, "player_3": S.IDLE})
    receiver = sim.receiver
    assert receiver is not None and sim.owner is None, "the short pass did not leave the foot"
    agent = f"player_{receiver.index}"
    assert not infos[agent]["could_act"] and infos["player_1"]["could_act"]
    in_flight = 0
    while sim.owner is None:
        _, _, terms, _, infos = env.step({a: S.BOTTOM for a in env.agents})
        assert not terms[agent]
        if sim.owner is None:
            in_flight += 1
            assert not infos[agent]["could_act"]
    assert in_flight >= 1 and sim.owner is receiver
    _, _, _, _, infos = env.step({a: S.RIGHT for a in env.agents})
    assert infos[agent]["could_act"], "the receiver acts again once it has the ball"


# ----------------------------------------------------------------------------- the joint env
def test_the_joint_observation_is_each_agents_row_its_id_and_the_state():
    task = DOMAIN.task("3v1-ma")
    env = make_task_env(task, reward="dense", **FROZEN)
    assert isinstance(env, ResumableJointEnv)
    lay = env.layout
    assert lay == AgentLayout(3, 115, 115)
    assert env.observation_space.shape == (3, 115 + 3 + 115)
    assert env.action_space == gym.spaces.MultiDiscrete([19, 19, 19])
    joint, _ = env.reset(seed=4)
    own, _ = task.make_parallel(reward="dense", **FROZEN).reset(seed=4)
    for k, agent in enumerate(env.agents):
        np.testing.assert_array_equal(joint[k, :115], own[agent])
        np.testing.assert_array_equal(joint[k, 115:118], np.eye(3)[k])
        np.testing.assert_array_equal(joint[k, 118:], env.parallel.state())


def test_the_joint_reward_is_the_agents_mean_and_could_act_is_per_agent():
    # breakthrough's start pays the carrier (player_1) 3 checkpoints: the team's mean is a third of that
    env = make_task_env(DOMAIN.task("breakthrough-ma"), reward="dense", attack_x=0.2, **FROZEN)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.array([S.IDLE, S.SLIDING, S.IDLE]))
    assert reward == pytest.approx(0.1) and info["dense_reward"] == pytest.approx(0.1)
    assert info["sparse_reward"] == 0.0
    _, _, _, _, info = env.step(np.array([S.IDLE, S.IDLE, S.IDLE]))
    assert info["could_act"].tolist() == [True, False, True]


@pytest.mark.parametrize("action", [np.array([1, 2]), np.array([1, 2, 19]), np.array([0.5, 1, 1]), "abc"])
def test_a_joint_action_that_is_not_one_per_agent_is_one_domain_error(action):
    env = make_task_env(DOMAIN.task("3v1-ma"))
    env.reset(seed=0)
    with pytest.raises(DomainError, match="one action per agent"):
        env.step(action)


def test_a_parallel_env_without_the_hooks_is_a_joint_env_that_reseeds():
    class NoHooks:
        def __init__(self):
            self.inner = parallel_env("3v1", agent_players=(1, 2, 3))
            self.possible_agents = self.inner.possible_agents
            self.state_space = self.inner.state_space

        def __getattr__(self, name):
            if name in ("get_sim_state", "set_sim_state"):
                raise AttributeError(name)
            return getattr(self.inner, name)

    env = JointEnv(NoHooks(), "no-hooks")
    assert not hasattr(env, "get_sim_state")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.int64))


# ----------------------------------------------------------------------------- MAPPO
LAYOUT = AgentLayout(n_agents=2, obs_dim=3, state_dim=2)
JOINT_OBS = gym.spaces.Box(-5.0, 5.0, (2, 7), np.float32)
JOINT_ACT = gym.spaces.MultiDiscrete([4, 4])


def _mappo(**config):
    return MAPPO(JOINT_OBS, JOINT_ACT, PPOConfig(normalize_obs=False, **config), layout=LAYOUT, seed=3)


def test_mappo_refuses_spaces_that_are_not_its_layouts():
    with pytest.raises(AlgorithmError, match="joint observation"):
        MAPPO(gym.spaces.Box(-1, 1, (2, 6)), JOINT_ACT, layout=LAYOUT)
    with pytest.raises(AlgorithmError, match="MultiDiscrete"):
        MAPPO(JOINT_OBS, gym.spaces.MultiDiscrete([4, 5]), layout=LAYOUT)


def test_the_actor_reads_own_observation_and_id_and_the_critic_id_and_state():
    # catches: the critic fed the actor's columns (or the whole row), the actor fed the state
    algo = _mappo()
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(5, 2, 7)).astype(np.float32)
    step = algo.act(obs)
    assert step.actions.shape == (5, 2) and step.log_probs.shape == (5,) and step.values.shape == (5,)
    np.testing.assert_allclose(step.log_probs, step.extras["agent_log_probs"].sum(1), rtol=1e-6)
    np.testing.assert_allclose(step.values, step.extras["agent_values"].mean(1), rtol=1e-6)
    other_state, other_own = obs.copy(), obs.copy()
    other_state[..., 5:] += 1.0
    other_own[..., :3] += 1.0
    values = algo.agent_values(obs)
    np.testing.assert_array_equal(algo.agent_values(other_own), values)
    assert not np.allclose(algo.agent_values(other_state), values)
    greedy = algo.act(obs, deterministic=True).actions
    logits = algo.actor(torch.as_tensor(obs.reshape(10, 7)[:, :5])).logits.detach().numpy()
    np.testing.assert_array_equal(greedy.reshape(-1), logits.argmax(1))
    state_logits = algo.actor(torch.as_tensor(other_state.reshape(10, 7)[:, :5])).logits.detach().numpy()
    np.testing.assert_array_equal(state_logits, logits)


def _two_step_rollout(algo):
    rollout = Rollout(2, 1, (2, 7), (2,))
    zeros = np.zeros((1, 2, 7), np.float32)
    values = [np.array([[0.5, 0.2]], np.float32), np.array([[0.4, 0.1]], np.float32)]
    could_act = [np.array([[True, False]]), np.array([[True, True]])]
    for t in range(2):
        extras = {"agent_log_probs": np.full((1, 2), -1.0, np.float32), "agent_values": values[t],
                  "could_act": could_act[t]}
        rollout.add(zeros, np.array([[1, 2]]), np.array([[1, 2]]), np.array([-2.0]), values[t].mean(1),
                    np.array([float(t)]), np.array([float(t == 1)]), np.array([0.0]), np.zeros(1), extras)
    rollout.finish(algo.value(zeros), zeros)
    return rollout


def test_mappo_gae_is_per_agent_on_the_team_reward_and_leaves_out_the_rows_that_could_not_act():
    # Team rewards 0, 1, terminated at t = 1; gamma 0.9, lambda 0.8. By hand:
    # agent 0: delta_1 = 1 - 0.4 = 0.6; delta_0 = 0.9 * 0.4 - 0.5 = -0.14; A_0 = -0.14 + 0.72 * 0.6 = 0.292
    # agent 1: delta_1 = 1 - 0.1 = 0.9 (A_0 = 0.538, but agent 1 could not act at t = 0: left out)
    # catches: the team's mean value in every agent's GAE, the masked rows kept, the rows out of order
    algo = _mappo(gamma=0.9, gae_lambda=0.8)
    rollout = _two_step_rollout(algo)
    batch = algo.prepare_batch(rollout, rollout.rewards)
    np.testing.assert_allclose(batch["advantages"].numpy(), [0.292, 0.6, 0.9], rtol=1e-5)
    np.testing.assert_allclose(batch["returns"].numpy(), [0.792, 1.0, 1.0], rtol=1e-5)
    np.testing.assert_allclose(batch["old_values"].numpy(), [0.5, 0.4, 0.1], rtol=1e-6)
    assert batch["actions"].tolist() == [1.0, 1.0, 2.0]
    assert batch["obs"].shape == (3, 5) and batch["critic_obs"].shape == (3, 4)


def test_mappo_gae_takes_each_agents_own_reward_when_given_one():
    # MA-GAIL's rewards are per agent: agent 1's t = 1 reward 2 instead of the team's 1 -> A = 2 - 0.1 = 1.9
    algo = _mappo(gamma=0.9, gae_lambda=0.8)
    rollout = _two_step_rollout(algo)
    per_agent = torch.tensor([[[0.0, 0.0]], [[1.0, 2.0]]])
    batch = algo.prepare_batch(rollout, per_agent)
    np.testing.assert_allclose(batch["advantages"].numpy(), [0.292, 0.6, 1.9], rtol=1e-5)


def test_magail_rewards_each_agent_by_its_own_row_and_not_where_it_could_not_act():
    from agents.gail import GAILConfig, gail_reward
    from agents.magail import MAGAIL

    algo = MAGAIL(JOINT_OBS, JOINT_ACT, GAILConfig(normalize_obs=False), demos=_demos(), layout=LAYOUT, seed=0)
    assert algo.disc.net[0].in_features == 5 + 4  # (o_i, id) and the one-hot action
    rollout = _two_step_rollout(algo)
    rollout.obs.copy_(torch.as_tensor(np.random.default_rng(3).normal(size=(2, 1, 2, 7)), dtype=torch.float32))
    reward = algo.discriminator_reward(rollout)
    assert reward.shape == (2, 1, 2) and reward[0, 0, 1] == 0.0  # agent 1 could not act at t = 0
    with torch.no_grad():
        rows = rollout.obs.reshape(4, 7)
        expected = gail_reward(algo.disc(rows[:, :5], rollout.env_actions.reshape(-1))).reshape(2, 1, 2)
    np.testing.assert_allclose(reward[rollout.extras["could_act"] > 0].numpy(),
                               expected[rollout.extras["could_act"] > 0].numpy(), rtol=1e-6)


def test_mappo_with_no_agent_able_to_act_learns_nothing():
    algo = _mappo()
    rollout = _two_step_rollout(algo)
    rollout.extras["could_act"].zero_()
    before = [p.clone() for p in algo.actor.parameters()]
    metrics = algo.update(rollout)
    assert metrics["charts/could_act"] == 0.0
    assert all(torch.equal(a, b) for a, b in zip(before, algo.actor.parameters(), strict=True))


def test_mappo_exported_policy_acts_as_the_trained_one():
    algo = _mappo()
    obs = np.random.default_rng(1).normal(size=(6, 2, 7)).astype(np.float32)
    policy = MAPPO.load_policy(algo.export_policy(), JOINT_OBS, JOINT_ACT)
    np.testing.assert_array_equal(policy.act(obs, deterministic=True).actions,
                                  algo.act(obs, deterministic=True).actions)


# ----------------------------------------------------------------------------- through the CLI
@pytest.mark.parametrize("task", MA_TASKS)
def test_mappo_trains_on_each_multi_agent_task_through_the_cli(tmp_path, task):
    proc = run_cli("--domain", "football", "--task", task, "--algo", "mappo", "--steps", "512", "--out",
                   str(tmp_path), *TINY, "--set", "train.eval_every=256")
    assert proc.returncode == 0, proc.stderr[-2000:]
    run_dir = only_run_dir(tmp_path)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["total_steps"] == 512 and summary["task"] == task
    config = json.loads((run_dir / "config.json").read_text())
    assert config["gym_id"] is None and config["env"]["agent_players"] == [1, 2, 3]
    header = (run_dir / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "charts/could_act" in header


@pytest.mark.parametrize("args,needle", [
    (["--task", "3v1-ma", "--algo", "ppo"], "ppo is a single-agent algorithm and football/3v1-ma"),
    (["--task", "3v1", "--algo", "mappo"], "mappo is a multi-agent algorithm and football/3v1"),
])
def test_an_algorithm_of_the_other_kind_is_one_line_and_exit_2(tmp_path, args, needle):
    proc = run_cli("--domain", "football", *args, "--out", str(tmp_path))
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], proc.stderr
    assert not any(tmp_path.iterdir())


def test_the_loop_takes_could_act_of_an_ended_episode_from_its_final_info():
    # catches: the reset's info read for an env whose episode ended (the key is then absent, or the wrong step's)
    from hypo_bench.training import Trainer

    both_ended = {"final_info": {"could_act": np.array([[True, False], [False, True]])}}
    assert Trainer._could_act(both_ended, np.array([True, True])).tolist() == [[True, False], [False, True]]
    one_ended = {"could_act": np.array([[True, True], [False, False]]),
                 "final_info": {"could_act": np.array([[False, False], [True, False]])}}
    assert Trainer._could_act(one_ended, np.array([False, True])).tolist() == [[True, True], [True, False]]


# ----------------------------------------------------------------------------- multi-agent HYPO
def _demos(n=12, seed=0):
    from agents.rollout import Demonstrations

    rng = np.random.default_rng(seed)
    obs = rng.normal(size=(n, 2, 7)).astype(np.float32)
    actions = rng.integers(0, 4, size=(n, 2))
    could_act = np.ones((n, 2), bool)
    could_act[::3, 1] = False  # agent 1 could not act on every third step
    starts = np.zeros(n, bool)
    starts[0] = True
    return Demonstrations(obs, actions, starts, could_act=could_act)


def _mahypo(**config):
    from agents.hypo import HYPOConfig
    from agents.mahypo import MAHYPO

    settings = dict(normalize_obs=False, guider_pretrain_steps=0, batch_size=8, disc_steps=1, guider_steps=1,
                    rollout_steps=2, **config)
    return MAHYPO(JOINT_OBS, JOINT_ACT, HYPOConfig(**settings), demos=_demos(), layout=LAYOUT, seed=1)


def test_mahypo_learns_from_every_agents_demo_rows_that_could_act():
    # catches: the joint steps as one sample, the rows that could not act kept, the state in the nets' input
    algo = _mahypo()
    demos = _demos()
    keep = demos.could_act.reshape(-1)
    assert algo.demo_obs.shape == (int(keep.sum()), 7) == (20, 7)
    np.testing.assert_array_equal(algo.demo_obs.numpy(), demos.observations.reshape(-1, 7)[keep])
    np.testing.assert_array_equal(algo.demo_actions.numpy(), demos.actions.reshape(-1)[keep])
    first = algo.guider.net[0]
    assert first.in_features == 5 and algo.disc.net[0].in_features == 5 + 4 + 1  # (o_i, id), one-hot a, log pi_b


def test_mahypo_demos_without_could_act_are_refused():
    from agents.hypo import HYPOConfig
    from agents.mahypo import MAHYPO
    from agents.rollout import Demonstrations

    d = _demos()
    with pytest.raises(AlgorithmError, match="could_act"):
        MAHYPO(JOINT_OBS, JOINT_ACT, HYPOConfig(guider_pretrain_steps=0),
               demos=Demonstrations(d.observations, d.actions, d.episode_starts), layout=LAYOUT)


def test_mahypo_buffer_holds_the_agents_rows_that_could_act_and_wraps_around():
    algo = _mahypo(agent_buffer_rollouts=2)
    rollout = _two_step_rollout(algo)  # 2 steps x 1 env x 2 agents, one row that could not act
    obs = np.arange(28, dtype=np.float32).reshape(2, 1, 2, 7)
    rollout.obs.copy_(torch.as_tensor(obs))
    for _ in range(3):
        algo._store(rollout)
    # capacity 2 rollouts x 4 rows = 8; 3 x 3 rows written: the ring wrapped once
    assert algo.buffer_size == 8 and algo.buffer_pos == 1
    rows = obs.reshape(4, 7)[[0, 2, 3]]
    expected = np.concatenate([rows, rows, rows])[-8:]
    stored = np.roll(algo.buffer_obs.numpy(), -algo.buffer_pos, axis=0)
    np.testing.assert_array_equal(stored, expected)


def _acted_rollout(algo, seed, could_act):
    """Two steps of one env acted by ``algo`` (its own extras stored), ``could_act(t)`` the flags of step t."""
    obs = np.random.default_rng(seed).normal(size=(1, 2, 7)).astype(np.float32)
    rollout = Rollout(2, 1, (2, 7), (2,))
    for t in range(2):
        step = algo.act(obs + t)
        rollout.add(obs + t, step.actions, step.actions, step.log_probs, step.values, np.zeros(1), np.zeros(1),
                    np.zeros(1), np.zeros(1), {**step.extras, "could_act": np.array(could_act(t))})
    rollout.finish(algo.value(obs), obs)
    return rollout


def test_mahypo_kl_target_is_each_rows_guider_at_collection():
    # catches: the per-row guider extras misaligned with the batch's rows after the could-act filter
    algo = _mahypo()
    rollout = _acted_rollout(algo, seed=2, could_act=lambda t: [[t == 1, True]])
    batch = algo.prepare_batch(rollout, rollout.rewards)
    assert batch["obs"].shape == (3, 5)
    with torch.no_grad():
        fresh = algo.guider(batch["obs"]).logits
    np.testing.assert_allclose(batch["guider_logits"].numpy(), fresh.numpy(), rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def ma_demos(tmp_path_factory):
    """A 3v1-ma demo dataset made by the real pipeline (MAPPO expert) on a tiny budget."""
    root, runs = tmp_path_factory.mktemp("ma_data"), tmp_path_factory.mktemp("ma_runs")
    proc = run_cli("--domain", "football", "--task", "3v1-ma", "--steps", "2048", "--out", str(root), "--runs",
                   str(runs), "--eval-every", "1024", "--eval-every-early", "512", "--eval-early-until", "1024",
                   "--candidates", "2", "--candidate-episodes", "2", "--reference-episodes", "4", "--episodes", "3",
                   module="hypo_bench.demos")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root / "football" / "3v1-ma"


def test_the_pipeline_makes_multi_agent_demos_with_every_agents_flags(ma_demos):
    from hypo_bench.datasets import load_demos

    env = make_task_env(DOMAIN.task("3v1-ma"))
    demos, info = load_demos(ma_demos / "demos", env.observation_space, env.action_space)
    assert demos.observations.shape[1:] == (3, 233) and demos.actions.shape[1:] == (3,)
    assert demos.could_act.shape == demos.actions.shape and demos.num_episodes == 3
    assert 0 < demos.could_act.mean() <= 1
    refs = json.loads((ma_demos / "references.json").read_text())
    assert refs["random_episodes"] == 4 and "mappo" in (refs["source_run_command"] or "")
    # catches: Minari dropping the references of an env without a Gymnasium spec (the joint env has none)
    assert (info["ref_min_score"], info["ref_max_score"]) == (refs["random"], refs["expert"])


MA_DEMO_ALGOS = {
    "mahypo": (["--set", "guider_pretrain_steps=20"], {"disc/acc_demo", "guider/bc_loss", "hypo/kl",
                                                       "charts/could_act"}),
    "magail": ([], {"disc/acc_demo", "gail/reward_mean", "charts/could_act"}),
    "mabc": (["--set", "steps_per_update=10"], {"bc/loss", "bc/action_error"}),
}


@pytest.mark.parametrize("algo", sorted(MA_DEMO_ALGOS))
def test_every_demo_learner_trains_on_multi_agent_demos_through_the_cli(tmp_path, ma_demos, algo):
    from hypo_bench.policies import load_policy

    extra, columns = MA_DEMO_ALGOS[algo]
    steps = "40" if algo == "mabc" else "512"
    loop = ["--num-envs", "2", "--set", "train.eval_episodes=2", "--no-progress"] if algo == "mabc" else TINY
    proc = run_cli("--domain", "football", "--task", "3v1-ma", "--algo", algo, "--steps", steps, "--out",
                   str(tmp_path), *loop, "--set", "train.eval_every=256", *extra, "--demos", str(ma_demos / "demos"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    run_dir = only_run_dir(tmp_path)
    header = (run_dir / "metrics.csv").read_text().splitlines()[0].split(",")
    assert columns <= set(header)
    policy = load_policy(run_dir / "checkpoints" / "last.pt")  # acts on joint observations without the demos
    env = make_task_env(DOMAIN.task("3v1-ma"))
    obs, _ = env.reset(seed=0)
    assert env.action_space.contains(policy.act(obs[None], deterministic=True).actions[0].astype(np.int64))
    config = json.loads((run_dir / "config.json").read_text())
    assert config["demos"]["path"] == str(ma_demos / "demos") and config["demos"]["transitions"] > 0


def test_single_agent_demos_for_a_multi_agent_task_are_one_line_and_exit_2(tmp_path, tiny_demos):
    proc = run_cli("--domain", "football", "--task", "3v1-ma", "--algo", "mahypo", "--out", str(tmp_path),
                   "--demos", str(tiny_demos / "demos"))
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "demo dataset" in lines[0], proc.stderr


# ----------------------------------------------------------------------------- the joint discriminator switch
def _joint_mahypo():
    from agents.mahypo import MAHYPO, MAHYPOConfig

    config = MAHYPOConfig(normalize_obs=False, guider_pretrain_steps=0, batch_size=8, disc_steps=1, guider_steps=1,
                          rollout_steps=2, disc_kind="joint")
    return MAHYPO(JOINT_OBS, JOINT_ACT, config, demos=_demos(), layout=LAYOUT, seed=1)


def test_the_joint_discriminator_sees_whole_steps_and_ignores_who_could_not_act():
    # catches: a step's agents scored apart, the action of an agent that could not act reaching D
    from agents.mahypo import NO_ACTION

    algo = _joint_mahypo()
    demos = _demos()
    assert algo.demo_obs.shape == (12, 2, 7)  # every step had an agent that could act
    np.testing.assert_array_equal(algo.demo_actions[0].numpy(), [demos.actions[0, 0], NO_ACTION])
    obs = algo.actor_view(algo.demo_obs[:4])
    actions = algo.demo_actions[:4].clone()
    base = algo._disc_logits(obs, actions)
    assert base.shape == (4,)
    actions[1, 1] = (actions[1, 1] + 1) % 4  # step 1: both agents acted
    assert algo._disc_logits(obs, actions)[1] != base[1]
    obs_masked = obs.clone()
    obs_masked[0, 1, :3] += 5.0  # step 0: agent 1 could not act; only its observation moved
    assert algo._disc_logits(obs_masked, algo.demo_actions[:4])[0] != base[0]  # its observation still counts
    as_action_0 = algo.demo_actions[:4].clone()
    as_action_0[0, 1] = 0.0  # the same step had agent 1 acted with action 0: not what "could not act" reads as
    assert algo._disc_logits(obs, as_action_0)[0] != base[0]
    log_pb = torch.zeros(4, 2)
    moved = log_pb.clone()
    moved[0, 1] = -3.0  # a log-probability of an agent that could not act does not reach D
    with torch.no_grad():
        assert algo.disc(obs, algo.demo_actions[:4], moved)[0] == algo.disc(obs, algo.demo_actions[:4], log_pb)[0]


def test_the_joint_guider_term_of_a_step_is_its_acting_agents_mean_nll():
    algo = _joint_mahypo()
    obs, actions = algo.actor_view(algo.demo_obs[:3]), algo.demo_actions[:3]
    with torch.no_grad():
        got = algo._guider_nll(obs, actions)
        expected = []
        for t in range(3):
            acting = [k for k in range(2) if actions[t, k] >= 0]
            logp = [algo.guider(obs[t, k][None]).log_prob(actions[t, k][None].long()) for k in acting]
            expected.append(-float(torch.cat(logp).mean()))
    np.testing.assert_allclose(got.numpy(), expected, rtol=1e-5)


def test_mahypo_with_the_joint_discriminator_updates():
    algo = _joint_mahypo()
    rollout = _acted_rollout(algo, seed=5, could_act=lambda t: [[True, t == 1]])
    metrics = algo.update(rollout)
    assert algo.buffer_obs.shape == (2 * algo.config.agent_buffer_rollouts, 2, 7) and algo.buffer_size == 2
    assert all(np.isfinite(v) for k, v in metrics.items() if k != "losses/explained_variance")
