"""The football domain's grf backend (the real Google Research Football engine).

The contract tests need gfootball (docker/install-grf.sh) and skip without it (the skip is allow-listed:
CI does not build the engine); run them with ``python -m pytest tests/test_football_grf.py``. The tests
of what happens without gfootball always run: they hide it from a subprocess.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, TINY, only_run_dir, run_cli

from domains.base import DomainError
from domains.football import DOMAIN, make_env, parallel_env
from domains.football import sim as S
from domains.football.config import GRF_SCENARIOS, make_config
from hypo_bench.testing import check_sim_state_hooks

GRF_SKIP = "gfootball (the real GRF engine) is not installed: docker/install-grf.sh builds it (CI does not)"
ACADEMY = ("academy_3_vs_1_with_keeper", "academy_corner", "academy_counterattack_easy", "academy_counterattack_hard",
           "academy_empty_goal", "academy_empty_goal_close", "academy_pass_and_shoot_with_keeper",
           "academy_run_pass_and_shoot_with_keeper", "academy_run_to_score", "academy_run_to_score_with_keeper",
           "academy_single_goal_versus_lazy")
"""gfootball 2.10.2's academy scenarios (test_the_academy_list_is_gfootballs checks it)."""
HIDE_GFOOTBALL = "import sys\nfor m in ('gfootball', 'gfootball_engine', 'gym'): sys.modules[m] = None\n"
"""Run first in a subprocess: importing any of them then raises ImportError, as where gfootball is absent."""


@pytest.fixture(scope="module")
def grf():
    """gfootball's env package (the tests that use it skip where it is not installed)."""
    pytest.importorskip("gfootball", reason=GRF_SKIP)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from gfootball import env as football
    return football


def _hidden(code: str, tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", HIDE_GFOOTBALL + code], capture_output=True, text=True,
                          cwd=str(tmp_path), timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})


# ------------------------------------------------------------------------ without gfootball (always run)
def test_without_gfootball_the_cli_prints_one_line_and_exits_2(tmp_path):
    # catches: importing gfootball or gym at import time, an ImportError or traceback instead of a
    # DomainError, a half-made run folder
    out = tmp_path / "runs"
    proc = _hidden("from hypo_bench.run import main\n"
                   f"sys.exit(main(['--domain', 'football', '--task', '3v1', '--set', 'env.backend=grf', '--algo', "
                   f"'ppo', '--steps', '2048', '--num-envs', '2', '--out', {str(out)!r}]))", tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith("hypo_bench.run: error: ") and "docker/install-grf.sh" in lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_without_gfootball_the_standin_is_unaffected(tmp_path):
    # catches: the stand-in (either view) needing gfootball or gym, or importing them on the way
    proc = _hidden("from domains.football import make_env, parallel_env\n"
                   "for task in ('breakthrough', '3v1'):\n"
                   "    env = make_env(task)\n"
                   "    env.reset(seed=0)\n"
                   "    for _ in range(50):\n"
                   "        env.step(env.action_space.sample())\n"
                   "    p = parallel_env(task)\n"
                   "    p.reset(seed=0)\n"
                   "    p.step({a: 0 for a in p.agents})\n"
                   "assert not any(k.split('.')[0] in ('gym', 'gfootball') and v is not None "
                   "for k, v in sys.modules.items())\n"
                   "print('ok')", tmp_path)
    assert proc.returncode == 0 and proc.stdout == "ok\n", proc.stderr


def test_without_gfootball_both_views_raise_one_domain_error(tmp_path):
    # catches: the parallel view or gymnasium.make taking another path than make_env's
    proc = _hidden("import gymnasium as gym, domains\n"
                   "from domains.base import DomainError\n"
                   "from domains.football import parallel_env\n"
                   "for build in (lambda: gym.make('hypo_bench/Football3v1-v0', backend='grf'),\n"
                   "              lambda: parallel_env('breakthrough', backend='grf')):\n"
                   "    try:\n"
                   "        build()\n"
                   "    except DomainError as exc:\n"
                   "        assert 'docker/install-grf.sh' in str(exc) and '\\n' not in str(exc)\n"
                   "    else:\n"
                   "        raise AssertionError('no DomainError')\n"
                   "print('ok')", tmp_path)
    assert proc.returncode == 0 and proc.stdout == "ok\n", proc.stderr


def test_backend_and_scenario_settings():
    # catches: a setting that does not reach the env's config, or a scenario silently ignored on the stand-in
    task = DOMAIN.task("3v1")
    assert task.config().backend == "standin" and task.config().scenario is None
    cfg = task.config(backend="grf", scenario="academy_corner")
    assert cfg.grf_scenario() == "academy_corner"
    assert make_config(task="3v1", backend="grf").grf_scenario() == "academy_3_vs_1_with_keeper"
    assert make_config(backend="grf").grf_scenario() == "breakthrough" == GRF_SCENARIOS["breakthrough"]
    with pytest.raises(DomainError, match="backend"):
        make_config(backend="real")
    with pytest.raises(DomainError, match="needs backend=grf"):
        make_config(scenario="academy_corner")
    with pytest.raises(DomainError, match="academy"):
        make_config(backend="grf", scenario="11_vs_11_stochastic")
    from hypo_bench.config import parse_value

    assert parse_value("academy_corner", str | None) == "academy_corner" and parse_value("none", str | None) is None


def test_only_the_adapter_imports_gym_or_gfootball():
    # catches: gym 0.25's API (or gfootball) leaking out of domains/football/grf.py; the breakthrough scenario
    # module, which only GRF imports and calls, takes GRF's names inside build_scenario
    allowed = {"gym": {"domains/football/grf.py"},
               "gfootball": {"domains/football/grf.py", "domains/football/grf_scenarios/breakthrough.py"},
               "gfootball_engine": {"domains/football/grf.py"}}
    found: dict[str, set[str]] = {}
    for package in ("hypo_bench", "domains", "agents"):
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(), str(path))):
                names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                         else [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module
                         else [])
                for name in names:
                    top = name.split(".")[0]
                    if top in allowed:
                        found.setdefault(top, set()).add(str(path.relative_to(ROOT)))
    for top, files in found.items():
        assert files <= allowed[top], (top, files - allowed[top])
    assert found["gfootball"]  # the scan sees the adapter's lazy imports (gym comes in through gfootball)


# ------------------------------------------------------------------------ with gfootball
def _play(env, action: int, limit: int = 500) -> tuple[int, bool, bool, dict]:
    """Step one action until the episode ends: steps taken, terminated, truncated, the last info."""
    for steps in range(1, limit + 1):  # noqa: B007  (returned below)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return steps, terminated, truncated, info


def _random_actions(seed: int, n: int = 2000) -> list[int]:
    return np.random.default_rng(seed).integers(0, 19, size=n).tolist()


def test_the_academy_list_is_gfootballs(grf):
    from gfootball.env import scenario_builder

    assert tuple(sorted(s for s in scenario_builder.all_scenarios() if s.startswith("academy_"))) == ACADEMY


def test_check_domain_on_the_grf_backend(grf):
    # catches: a missing info key, reward != info[setting], is_success missing at the end, an observation
    # outside the space, and the same seed not repeating the trajectory (the engine seed not set per reset)
    # The multi-agent tasks choose their agents (agent_players), which the engine's view does not: they refuse it.
    from hypo_bench.testing import check_task

    single = [name for name, task in DOMAIN.tasks.items() if not task.multi_agent]
    assert single == ["breakthrough", "3v1"]
    for name in single:
        check_task(DOMAIN, name, steps=300, backend="grf")
    for name in set(DOMAIN.tasks) - set(single):
        with pytest.raises(DomainError, match="agent_players is the stand-in's"):
            DOMAIN.task(name).make_parallel(backend="grf")


def test_gymnasium_check_env_with_sticky_bits(grf):
    from gymnasium.utils.env_checker import check_env

    env = make_env("3v1", reward="dense", backend="grf", sticky_actions_obs=True)
    assert env.observation_space.shape == (125,) and env.observation_space == make_env(
        "3v1", sticky_actions_obs=True).observation_space
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_parallel_api(grf, task):
    from pettingzoo.test import parallel_api_test

    env = parallel_env(task, reward="dense", backend="grf")
    parallel_api_test(env, num_cycles=300)
    env.close()


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_parallel_view_binds_player_i_and_missing_agents_play_grfs_ai(grf, task):
    # catches: agent names other than the stand-in's, controller i not driving left player i, a missing
    # agent's action not being GRF's built-in AI (controlled players given no action stand still)
    env = parallel_env(task, reward="dense", backend="grf", sticky_actions_obs=True)
    standin = parallel_env(task)
    assert env.possible_agents == standin.possible_agents
    obs, _ = env.reset(seed=3)
    for i, agent in enumerate(env.agents):
        assert obs[agent][S.OBS_ACTIVE + i] == 1.0 and obs[agent][S.OBS_ACTIVE:S.OBS_ACTIVE + 11].sum() == 1
    start = env.state()
    assert start.shape == (115,) and start[S.OBS_ACTIVE:S.OBS_ACTIVE + 11].sum() == 0
    for _ in range(10):  # the carrier runs right with sprint on; the others: GRF's AI
        obs, rewards, terms, truncs, infos = env.step({"player_1": S.RIGHT})
        if not env.agents:
            break
    assert obs["player_1"][115 + S.RIGHT - 1] == 1.0  # its own sticky direction
    others = [0, 1, 4, 5, 6, 7]  # the keeper's and the two other attackers' xy: GRF's AI moved them
    assert np.abs(env.state()[others] - start[others]).max() > 0.01  # (given idle, they stand: 0 exactly)
    for agent in env.possible_agents:
        assert set(infos[agent]) >= {"sparse_reward", "dense_reward", "score_reward"}
    env.close()


def _reference(grf, level: str, engine_seed: int, rewards: str):
    """gfootball's own env, its simple115v2 representation, on the adapter's engine seed."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gym 0.25's wrappers warn of the old step API gfootball uses
        env = grf.create_environment(env_name=level, representation="simple115v2", rewards=rewards, logdir="",
                                     write_goal_dumps=False, write_full_episode_dumps=False,
                                     other_config_options={"game_engine_random_seed": engine_seed})
    return env, env.reset()


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_observation_and_both_rewards_equal_gfootballs_own(grf, task):
    # catches: another observation than gfootball's simple115v2 (fixed positions, its active player), sticky
    # bits not the raw ones, sparse not GRF's scoring, dense not GRF's scoring,checkpoints
    env = make_env(task, reward="dense", backend="grf", sticky_actions_obs=True)
    level = env.match.game._config["level"]
    low, high = env.observation_space.low[:115], env.observation_space.high[:115]
    steps = 0
    for seed in (0, 1, 2):
        obs, info = env.reset(seed=seed)
        scoring, first = _reference(grf, level, info["engine_seed"], "scoring")
        checkpoints, _ = _reference(grf, level, info["engine_seed"], "scoring,checkpoints")
        np.testing.assert_array_equal(obs[:115], np.clip(first, low, high))
        for action in _random_actions(seed):
            obs, reward, terminated, truncated, info = env.step(action)
            ref_obs, ref_sparse, ref_done, _ = scoring.step(action)
            ref_obs2, ref_dense, _, _ = checkpoints.step(action)
            np.testing.assert_array_equal(ref_obs, ref_obs2)
            np.testing.assert_array_equal(obs[:115], np.clip(ref_obs, low, high))
            sticky = scoring.unwrapped.observation()[0]["sticky_actions"]
            np.testing.assert_array_equal(obs[115:], sticky)
            assert info["sparse_reward"] == ref_sparse and info["dense_reward"] == pytest.approx(ref_dense)
            assert reward == info["dense_reward"]
            steps += 1
            assert (terminated or truncated) == ref_done
            if ref_done:
                break
        scoring.close()
        checkpoints.close()
    assert steps > 50
    env.close()


def test_terminated_and_truncated_are_kept_apart(grf):
    # catches: a time-out reported as terminated (or an academy end as truncated), is_success on a time-out
    env = make_env("breakthrough", backend="grf", max_steps=30)  # far from the line: nothing happens in 3 s
    env.reset(seed=0)
    steps, terminated, truncated, info = _play(env, S.IDLE)
    # GRF's game_duration N ends after N + 1 steps (its reset observation says steps_left N + 1)
    assert (steps, terminated, truncated) == (31, False, True)
    assert info["end_reason"] == "time_limit" and info["is_success"] is False
    assert env.match.raw[0]["steps_left"] == 0
    env.close()
    env = make_env("3v1", backend="grf")
    # (seed, action) -> how GRF 2.10.2 ends the episode (measured; the engine is pinned and seeded)
    cases = {(0, S.BOTTOM): "out_of_play", (0, S.RIGHT): "possession_change", (3, S.LEFT): "goal",
             (5, S.IDLE): "time_limit"}
    for (seed, action), reason in cases.items():
        env.reset(seed=seed)
        steps, terminated, truncated, info = _play(env, action)
        assert info["end_reason"] == reason, (seed, action, info)
        assert (terminated, truncated) == ((False, True) if reason == "time_limit" else (True, False))
        assert steps == 401 if reason == "time_limit" else steps < 401
    assert info["is_success"] is False
    assert env.match.raw[0]["steps_left"] == 0
    env.close()


def test_a_goal_is_success_and_a_conceded_one_is_not(grf):
    # catches: is_success not set by a goal of the left team, or set by any goal
    env = make_env("3v1", backend="grf")
    env.reset(seed=3)
    _, _, _, info = _play(env, S.LEFT)  # at its own goal (GRF 2.10.2, this seed: an own goal at step 178)
    assert info["end_reason"] == "goal" and info["sparse_reward"] == -1.0 and info["is_success"] is False
    env.close()
    env = make_env("3v1", backend="grf", scenario="academy_empty_goal_close")
    for seed in range(5):
        env.reset(seed=seed)
        dense = 0.0
        for _ in range(100):
            _, _, terminated, truncated, info = env.step(S.SHOT)
            dense += info["dense_reward"]
            if terminated or truncated:
                break
        if info.get("end_reason") == "goal":
            break
    assert info["end_reason"] == "goal" and terminated and not truncated
    assert info["is_success"] is True and info["sparse_reward"] == 1.0
    assert dense == pytest.approx(2.0)  # the goal pays the checkpoints not yet collected
    env.close()


def test_seeding_repeats_an_episode_whatever_came_before(grf):
    # catches: an episode depending on the env's history (GRF's own reverse_team_processing is fixed by the
    # first episode's seed), or successive unseeded episodes repeating one another
    actions = _random_actions(7, 200)

    def trace(env, seed=None):
        obs, info = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            obs, _, terminated, truncated, _ = env.step(a)
            out.append(obs)
            if terminated or truncated:
                break
        return info["engine_seed"], np.array(out)

    env = make_env("3v1", backend="grf")
    seeds = set()
    for s in range(4):  # engine seeds of both parities before
        seeds.add(trace(env, seed=100 + s)[0])
    first_seed, first = trace(env, seed=5)
    later = [trace(env) for _ in range(3)]
    again_seed, again = trace(env, seed=5)
    assert first_seed == again_seed
    np.testing.assert_array_equal(first, again)
    assert len({s for s, _ in later} | {first_seed}) == 4
    assert any(len(t) != len(first) or not np.array_equal(t, first) for _, t in later)
    fresh = make_env("3v1", backend="grf")  # another env, the same seed: the same episode
    np.testing.assert_array_equal(trace(fresh, seed=5)[1], first)
    env.close()
    fresh.close()


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_a_restored_sim_state_continues_the_same_episodes(grf, task):
    """A restored state (through a checkpoint file, into another env reset from another seed), mid-episode with
    checkpoints collected, gives the same steps and next episodes: what makes a resumed training on the engine the
    uninterrupted one. catches: a Python-side value gfootball keeps beside the engine (the checkpoints collected,
    the previous game mode and owner, the reset RNG) left out of the state."""
    original, fresh = DOMAIN.make(task, reward="dense", backend="grf"), DOMAIN.make(task, reward="dense", backend="grf")

    def collected(env) -> int:
        return sum(env.unwrapped.match._checkpoint_wrapper()._collected_checkpoints.values())

    original.reset(seed=3)
    fresh.reset(seed=99)
    fresh.step(0)
    # Running forward (action 5) collects checkpoints: the original holds more than the fresh env when restored,
    # and running on collects more (paid once on the original, twice on an env that kept its own count).
    while collected(original) <= collected(fresh):
        _, _, terminated, truncated, _ = original.step(5)
        assert not (terminated or truncated), "running forward lost the ball before a checkpoint"
    rng = np.random.default_rng(0)
    steps = iter(range(10**6))
    ended = check_sim_state_hooks(original, fresh, lambda env: 5 if next(steps) < 20 or rng.random() < 0.3
                                  else int(rng.integers(19)), steps=600,
                                  info_keys=("sparse_reward", "dense_reward", "active", "end_reason"))
    assert ended >= 3, "too few episodes ended to test the reset RNG"
    original.close()
    fresh.close()


def test_a_state_restored_one_step_before_the_episode_ends(grf):
    """catches: gfootball's step count left at the fresh env's 0, so the restored episode's last step looks like a
    first step and gfootball writes a dump with the writer it has just dropped (an AttributeError that ended a
    resumed training on the engine)."""
    original, fresh = DOMAIN.make("3v1", backend="grf"), DOMAIN.make("3v1", backend="grf")
    original.reset(seed=4)
    length = 0
    while True:  # run at the defender until the episode ends
        _, _, terminated, truncated, _ = original.step(5)
        length += 1
        if terminated or truncated:
            break
    assert length > 2
    original.reset(seed=4)
    for _ in range(length - 1):
        original.step(5)
    fresh.reset(seed=99)
    ended = check_sim_state_hooks(original, fresh, lambda env: 5, steps=40, info_keys=("end_reason",))
    assert ended >= 2
    original.close()
    fresh.close()


def test_a_damaged_engine_state_is_one_domain_error(grf):
    # catches: the damaged snapshot reaching the engine, which ends the process instead of raising
    env = DOMAIN.make("3v1", backend="grf")
    env.reset(seed=0)
    state = env.unwrapped.get_sim_state()
    state["match"]["engine"] = b"not an engine state"
    with pytest.raises(DomainError):
        env.unwrapped.set_sim_state(state)
    env.close()


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_reset_layout_equals_the_standins(grf, task):
    # catches: the right team not turned into GRF's own frame, a wrong carrier or player order, missing
    # players not -1; GRF reports positions about 1% larger than the scenario places them (measured)
    real_env, standin_env = DOMAIN.make(task, backend="grf"), DOMAIN.make(task)  # the tasks as registered
    real, standin = real_env.reset(seed=0)[0], standin_env.reset(seed=0)[0]
    real_env.close()
    for offset in (S.OBS_LEFT_POS, S.OBS_RIGHT_POS):
        np.testing.assert_allclose(real[offset:offset + 22], standin[offset:offset + 22], rtol=0.02, atol=0.002)
    np.testing.assert_allclose(real[S.OBS_BALL_POS:S.OBS_BALL_POS + 2], standin[S.OBS_BALL_POS:S.OBS_BALL_POS + 2],
                               atol=0.02)  # GRF's ball starts 0.02 ahead of the carrier, the stand-in's 0.5 m
    # (GRF's reset has nobody on the ball and the keeper active, the stand-in's the carrier: docs/football.md)


def test_breakthrough_overrides_make_their_own_scenario(grf):
    # catches: a changed layout silently running the default one (GRF knows a scenario by module name only)
    env = make_env("breakthrough", backend="grf", line_defenders=2, attack_x=0.0)
    obs = env.reset(seed=0)[0]
    assert obs[S.OBS_LEFT_POS + 2] == pytest.approx(0.0, abs=0.01)
    assert obs[S.OBS_RIGHT_POS + 6] == -1.0 and obs[S.OBS_RIGHT_POS + 4] > 0  # keeper + 2 defenders
    env.close()
    with pytest.raises(DomainError, match="own layout"):
        make_env("3v1", backend="grf", left_positions=((-1.0, 0.0), (0.5, 0.0)))
    with pytest.raises(DomainError, match="unknown GRF academy scenario"):
        make_env("3v1", backend="grf", scenario="academy_nope")


@pytest.mark.parametrize("scenario", ACADEMY)
def test_each_academy_scenario_constructs_resets_and_steps(grf, scenario):
    # catches: a scenario the adapter cannot run in either view, or GRF writing files (dumps, logs)
    env = make_env("3v1", backend="grf", scenario=scenario)
    logdir = env.match.logdir
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    ended = 0
    for action in _random_actions(0, 150):
        obs, _, terminated, truncated, info = env.step(action)
        assert env.observation_space.contains(obs) and {"sparse_reward", "dense_reward"} <= set(info)
        if terminated or truncated:
            ended += 1
            env.reset()
    parallel = parallel_env("3v1", backend="grf", scenario=scenario)
    obs, _ = parallel.reset(seed=0)  # raises unless GRF binds controller i to left player i
    parallel.step({})
    parallel.close()
    assert list(Path(logdir).iterdir()) == []
    env.close()


def test_the_cli_trains_ppo_on_the_real_engine(grf, tmp_path):
    # catches: the backend not reaching the training envs through --set, or the harness failing on it
    proc = run_cli("--domain", "football", "--task", "3v1", "--set", "env.backend=grf", "--algo", "ppo",
                   "--steps", "2048", "--num-envs", "2", "--set", "train.eval_episodes=2", "--no-progress",
                   "--out", str(tmp_path), timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    config = (only_run_dir(tmp_path) / "config.json").read_text()
    assert '"backend": "grf"' in config
    shown = run_cli("--domain", "football", "--set", "env.backend=grf", "--algo", "ppo", "--show-config")
    assert shown.returncode == 0 and any(line.split()[:2] == ["backend", "grf"] for line in shown.stdout.splitlines())


def test_a_resumed_training_on_the_engine_is_the_uninterrupted_one(grf, tmp_path):
    # catches: the grf envs missing the harness's simulator-state hooks (a resume would reseed the engine's
    # episodes and a run spanning sessions would not be the one its command makes)
    import csv
    import json
    import shutil

    from hypo_bench.files import load_state, save_state

    def rows(run_dir):
        with open(run_dir / "metrics.csv", newline="") as fh:
            return [{k: v for k, v in row.items() if k not in ("wall_time_s", "charts/SPS")}
                    for row in csv.DictReader(fh)]

    demos = ROOT / "hypo_bench" / "data" / "football" / "3v1" / "demos"
    args = ["--domain", "football", "--task", "3v1", "--set", "env.backend=grf", "--algo", "hypo", "--steps", "1024",
            "--demos", str(demos), "--seed", "1", *TINY, "--set", "train.eval_every=256",
            "--set", "train.snapshot_policies=true"]
    full = tmp_path / "full"
    proc = run_cli(*args, "--out", str(full), timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    full_dir = only_run_dir(full)
    run_dir = tmp_path / "resumed" / full_dir.name
    shutil.copytree(full_dir, run_dir)
    (run_dir / "summary.json").unlink()
    state = load_state(run_dir / "checkpoints" / f"step_{512:09d}.pt", "checkpoint")
    assert state["global_step"] == 512 and len(state["sim_states"]) == 2
    save_state(state, run_dir / "checkpoints" / "last.pt")
    proc = run_cli("--resume", str(run_dir), "--no-progress", timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert rows(run_dir) == rows(full_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (summary["resumed_at"], summary["reseeded_at"]) == ([512], [])
