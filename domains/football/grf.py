"""The football tasks on the real Google Research Football engine (``env.backend=grf``).

The same contract as the stand-in (:mod:`domains.football.env`, :mod:`domains.football.core`):
the same observation space (simple115v2, computed by gfootball's own ``Simple115StateWrapper``
conversion with fixed positions from GRF's raw observation, plus the 10 sticky-action bits when
``sticky_actions_obs`` is on, clipped into the stand-in's Box), ``Discrete(19)`` in GRF's order,
``info["sparse_reward"]`` (GRF ``scoring``), ``info["dense_reward"]`` (GRF ``scoring,checkpoints``),
``info["score_reward"]``, ``is_success`` (the left team ahead when the episode ends), and the
multi-agent view with the same agent names (``player_i`` = left player i).

* :class:`GRFFootballEnv`: GRF's single-agent mode (one controller, GRF switches the active player);
* :class:`GRFParallelEnv`: one GRF controller per left player (GRF then binds controller i to player i).

This is the only module that imports gym (0.25) or gfootball, and only when a grf env is built:
gfootball's gym 0.25 API (``reset`` returns the observation, ``step`` four values) stays here.
Episodes end as GRF ends them; ``truncated`` is GRF's game duration running out (raw ``steps_left``
0), ``terminated`` the academy ends (goal, ball out of play, change of possession). Each reset draws
the engine's seed from the env's seeded generator, so ``reset(seed=s)`` repeats an episode.
What GRF does and how it was checked: docs/football.md, "The real GRF backend".
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import shutil
import sys
import tempfile
import types
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from domains import base
from domains.base import DomainError, check_agent_names, check_reward_setting
from domains.football.config import FootballConfig, make_config, resolve_config
from domains.football.core import observation_space
from domains.football.sim import N_ACTIONS, OBS_SIZE

INSTALL_HINT = ("the football grf backend needs the real GRF engine (gfootball 2.10.2 with gym 0.25.2 and its "
                "system packages): run docker/install-grf.sh in this environment")
ENGINE_SEEDS = 2_000_000_001
"""Engine seeds are drawn from [0, 2e9], the range gfootball draws its own from."""
BUILTIN_AI = 19
"""GRF's ``builtin_ai`` action (action set v2): the multi-agent view's action for a missing agent."""
GRF_DURATION = 400
"""The game duration of every GRF academy scenario (steps)."""


def _gfootball() -> types.SimpleNamespace:
    """gfootball's modules the adapter uses, or one DomainError saying what to install."""
    try:
        # gym 0.25 prints a notice (unmaintained, no numpy 2) on import and warns; with gfootball it works
        with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
            warnings.simplefilter("ignore")
            import gfootball_engine  # noqa: F401  (a build without its engine would fail later, less clearly)
            from gfootball import env as football
            from gfootball.env import observation_processor, scenario_builder, wrappers
    except ImportError as exc:
        raise DomainError(INSTALL_HINT) from exc
    return types.SimpleNamespace(football=football, scenario_builder=scenario_builder, wrappers=wrappers,
                                 observation_processor=observation_processor)


def register_scenario(config: FootballConfig) -> str:
    """The GRF level name of ``config``'s scenario, the breakthrough module put where GRF imports it."""
    grf = _gfootball()
    name = config.grf_scenario()
    if name != "breakthrough":
        if config.left_positions is not None or config.right_positions is not None:
            raise DomainError(f"left_positions/right_positions: GRF's {name} has its own layout (grf backend)")
        if config.max_steps != GRF_DURATION:
            raise DomainError(f"max_steps={config.max_steps}: GRF's {name} lasts {GRF_DURATION} steps (grf backend)")
        academy = sorted(s for s in grf.scenario_builder.all_scenarios() if s.startswith("academy_"))
        if name not in academy:
            raise DomainError(f"unknown GRF academy scenario {name!r} (valid: {', '.join(academy)})")
        return name
    from domains.football.grf_scenarios import breakthrough

    layout = config.layout()
    module: Any = breakthrough
    if (layout, config.max_steps) != (breakthrough.default_config().layout(), GRF_DURATION):
        # another layout or duration: a module of its own (GRF knows a scenario by its module name only)
        name = "breakthrough_" + hashlib.sha256(repr((layout, config.max_steps)).encode()).hexdigest()[:12]
        module = types.ModuleType(f"gfootball.scenarios.{name}")
        module.build_scenario = functools.partial(breakthrough.build_scenario, layout=layout,
                                                  max_steps=config.max_steps)
    sys.modules.setdefault(f"gfootball.scenarios.{name}", module)
    return name


class _Match:
    """One gfootball env (gym 0.25 API, raw observations, GRF's scoring and checkpoint rewards) with
    ``controllers`` left-team controllers, and why its episode ended."""

    def __init__(self, config: FootballConfig, controllers: int, action_set: str) -> None:
        grf = _gfootball()
        self.wrappers = grf.wrappers
        self._observation_processor = grf.observation_processor.ObservationProcessor
        level = register_scenario(config)
        self.logdir = tempfile.mkdtemp(prefix="hypo_bench_grf_")  # dumps and videos are off; GRF wants a folder
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # gym 0.25's wrappers warn of their old step API, which gfootball uses
                self.env = grf.football.create_environment(
                    env_name=level, representation="raw", rewards="scoring,checkpoints", write_goal_dumps=False,
                    write_full_episode_dumps=False, write_video=False, render=False, logdir=self.logdir,
                    number_of_left_players_agent_controls=controllers,
                    other_config_options={"action_set": action_set})
        except BaseException:
            shutil.rmtree(self.logdir, ignore_errors=True)
            raise
        self.game = self.env.unwrapped  # gfootball's FootballEnv: its config and raw observation
        self.rules = self.game._config.ScenarioConfig()
        self.raw: list[dict] = self.game.observation()
        self._prev_mode = self._prev_owner = -1
        self.n_left = len(self.raw[0]["left_team"])

    def reset(self, engine_seed: int) -> list[dict]:
        """A new episode on ``engine_seed``: the raw observation of every controller."""
        cfg = self.game._config
        cfg["game_engine_random_seed"] = engine_seed
        # GRF derives this from the seed of the env's first episode only; from each episode's own here, so an
        # episode depends on its seed alone
        cfg["reverse_team_processing"] = bool(engine_seed % 2)
        self.raw = self.env.reset()
        self._prev_mode = self.raw[0]["game_mode"]
        self._prev_owner = self.raw[0]["ball_owned_team"]
        return self.raw

    def step(self, actions: list[int]) -> tuple[np.ndarray, float, bool, str]:
        """Dense reward per controller, GRF's scoring reward, done, and the end reason ("" while running)."""
        self.raw, dense, done, info = self.env.step(actions)
        dense = np.atleast_1d(np.asarray(dense, dtype=np.float64))
        score = float(info["score_reward"])
        o = self.raw[0]
        mode, owner = o["game_mode"], o["ball_owned_team"]
        reason = ""
        if done:  # GRF's own end tests (football_env_core.step), in its order
            rules = self.rules
            if score != 0 and rules.end_episode_on_score:
                reason = "goal"
            elif rules.end_episode_on_out_of_play and mode != 0 and self._prev_mode == 0:
                reason = "out_of_play"
            elif (rules.end_episode_on_possession_change and owner != -1 and self._prev_owner != -1
                  and owner != self._prev_owner):
                reason = "possession_change"
            else:
                reason = "time_limit" if o["steps_left"] <= 0 else "engine"
        self._prev_mode = mode
        if owner != -1:
            self._prev_owner = owner
        return dense, score, done, reason

    def _checkpoint_wrapper(self) -> Any:
        env = self.env
        while not isinstance(env, self.wrappers.CheckpointRewardWrapper):
            env = env.env
        return env

    def get_state(self) -> dict[str, Any]:
        """The match where it stands, as plain data: the engine's own snapshot (bytes) and the Python-side
        values gfootball keeps beside it (its ``get_state`` pickles those; this never unpickles)."""
        core = self.game._env  # gfootball's FootballEnvCore; its _env is the C++ engine
        kept = core._state
        engine = bytes(core._env.get_state(b""))
        return {
            "engine": engine, "engine_sha256": hashlib.sha256(engine).hexdigest(),
            "engine_state": int(core._env.state), "waiting": int(core._env.waiting_for_game_count),
            "score_diff": int(kept.previous_score_diff), "grf_mode": int(kept.previous_game_mode),
            "grf_owner": int(kept.prev_ball_owned_team),
            "collected": {int(k): int(v) for k, v in self._checkpoint_wrapper()._collected_checkpoints.items()},
            "seed": int(self.game._config["game_engine_random_seed"]),
            "reverse": bool(self.game._config["reverse_team_processing"]),
            "prev_mode": int(self._prev_mode), "prev_owner": int(self._prev_owner),
            "step_count": int(core._step_count),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_state` returned. The engine parses its snapshot in C++ and ends the process
        on one it cannot read, so a snapshot whose digest is not the one saved with it is refused first (a
        damaged checkpoint; a checkpoint made to harm is trusted no more than any other native file)."""
        engine = bytes(state["engine"])
        if hashlib.sha256(engine).hexdigest() != state.get("engine_sha256"):
            raise DomainError("the saved GRF engine state is damaged (its digest does not match)")
        cfg, core = self.game._config, self.game._env
        cfg["game_engine_random_seed"], cfg["reverse_team_processing"] = int(state["seed"]), bool(state["reverse"])
        core._env.set_state(engine)
        core._env.state = type(core._env.state).values[int(state["engine_state"])]
        core._env.waiting_for_game_count = int(state["waiting"])
        if not core._retrieve_observation():
            raise DomainError("the saved GRF engine state does not hold a match in play")
        kept = core._state
        kept.previous_score_diff, kept.previous_game_mode = int(state["score_diff"]), int(state["grf_mode"])
        kept.prev_ball_owned_team = int(state["grf_owner"])
        # gfootball writes a dump on an episode's first step and drops its dump writer when an episode ends: a
        # restored episode that ends on its next step must not look like a first step. (States saved before this
        # value was kept: the engine's own step count, the same number after an academy reset.)
        core._step_count = int(state.get("step_count", core._step))
        if core._trace is None:
            core._trace = self._observation_processor(core._config)
        self._checkpoint_wrapper()._collected_checkpoints = {int(k): int(v) for k, v in state["collected"].items()}
        self.game._cached_observation = None
        self.raw = self.game.observation()
        self._prev_mode, self._prev_owner = int(state["prev_mode"]), int(state["prev_owner"])

    def observation(self, raw: dict, sticky: bool, low: np.ndarray, high: np.ndarray,
                    active: int | None = None) -> np.ndarray:
        """simple115v2 by gfootball's own conversion (+ the sticky bits), clipped into the stand-in's Box."""
        if active is not None:
            raw = {**raw, "active": active}
        values = self.wrappers.Simple115StateWrapper.convert_observation([raw], True)[0]
        if sticky:
            values = np.concatenate([values, np.asarray(raw["sticky_actions"], dtype=np.float32)])
        return np.clip(values, low, high).astype(np.float32, copy=False)

    def close(self) -> None:
        self.env.close()
        shutil.rmtree(self.logdir, ignore_errors=True)


def _check(config: FootballConfig, render_mode: str | None) -> None:
    if config.backend != "grf":
        raise DomainError(f"the grf adapter runs backend=grf, not {config.backend!r}")
    if render_mode is not None:
        raise DomainError(f"render_mode {render_mode!r}: the grf backend does not render (the stand-in does)")


def _end_info(raw: dict, reason: str) -> dict[str, Any]:
    return {"is_success": bool(raw["score"][0] > raw["score"][1]), "end_reason": reason}


class GRFFootballEnv(gym.Env):
    """GRF's single-agent mode: the agent drives GRF's active player, GRF's AI everyone else."""

    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(self, reward: str = "sparse", render_mode: str | None = None, **config: Any) -> None:
        check_reward_setting(reward)
        self.config = make_config(**config)
        _check(self.config, render_mode)
        self.reward_setting = reward
        self.render_mode = None
        self.scenario = self.config.grf_scenario()
        self.match = _Match(self.config, controllers=1, action_set="default")
        self.observation_space = observation_space(self.config)
        self.action_space = spaces.Discrete(N_ACTIONS)
        self._low, self._high = self.observation_space.low, self.observation_space.high
        self._sticky = self.config.sticky_actions_obs
        self.task_name = f"football/{self.config.task} (grf {self.scenario})"
        """What a refused action's DomainError names."""

    def _obs(self) -> np.ndarray:
        return self.match.observation(self.match.raw[0], self._sticky, self._low, self._high)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        engine_seed = int(self.np_random.integers(0, ENGINE_SEEDS))
        self.match.reset(engine_seed)
        return self._obs(), {"active": int(self.match.raw[0]["active"]), "engine_seed": engine_seed}

    def step(self, action):
        action, _ = base.check_action(self.task_name, self.action_space, action)  # Discrete: never clipped
        dense, sparse, done, reason = self.match.step([int(action)])
        raw = self.match.raw[0]
        info: dict[str, Any] = {"sparse_reward": sparse, "dense_reward": float(dense[0]), "score_reward": sparse,
                                "active": int(raw["active"]), base.ACTION_CLIP_COUNT: 0}
        if done:
            info.update(_end_info(raw, reason))
        reward = info["dense_reward"] if self.reward_setting == "dense" else sparse
        terminated = done and reason != "time_limit"
        return self._obs(), reward, terminated, done and not terminated, info

    # The harness's optional exact-resume hook (domains.base.SIM_STATE_HOOKS), as plain data.
    def get_sim_state(self) -> dict[str, Any]:
        """The match (:meth:`_Match.get_state`) and the reset RNG."""
        return {"match": self.match.get_state(), "rng": self.np_random.bit_generator.state}

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_sim_state` returned."""
        self.match.set_state(state["match"])
        self.np_random.bit_generator.state = state["rng"]

    def render(self) -> None:
        return None

    def close(self) -> None:
        match, self.match = getattr(self, "match", None), None
        if match is not None:
            match.close()


class GRFParallelEnv(ParallelEnv):
    """One GRF controller per left player: ``player_i`` drives left player i (the keeper is ``player_0``).
    An agent missing from the actions dict plays GRF's built-in AI (its ``builtin_ai`` action)."""

    metadata = {"name": "football_grf_v0", "render_modes": [], "render_fps": 10, "is_parallelizable": True}

    def __init__(self, reward: str = "sparse", render_mode: str | None = None,
                 config: FootballConfig | None = None, **kwargs: Any) -> None:
        check_reward_setting(reward)
        config = resolve_config(config, kwargs)
        _check(config, render_mode)
        self.config = config
        self.reward_setting = reward
        self.render_mode = None
        self.match = _Match(config, controllers=self._count_left(config), action_set="v2")
        self.possible_agents = [f"player_{i}" for i in range(self.match.n_left)]
        self.agents: list[str] = []
        self._obs_space = observation_space(config)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._low, self._high = self._obs_space.low, self._obs_space.high
        self._np_random: np.random.Generator | None = None

    @staticmethod
    def _count_left(config: FootballConfig) -> int:
        """Left players of a GRF scenario (its scenario config, built without an engine)."""
        grf = _gfootball()
        level = register_scenario(config)
        return len(grf.football.config.Config({"level": level}).ScenarioConfig().left_team)

    def observation_space(self, agent: str) -> spaces.Box:
        """The same Box object for every agent (PettingZoo requires the identical object)."""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """The same Discrete(19) object for every agent."""
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        engine_seed = int(self._np_random.integers(0, ENGINE_SEEDS))
        raw = self.match.reset(engine_seed)
        controlled = [int(o["active"]) for o in raw]
        if controlled != list(range(len(self.possible_agents))):  # GRF's identity mapping (docs/football.md)
            raise DomainError(f"GRF bound its controllers to left players {controlled}, not one each in order")
        self.agents = list(self.possible_agents)
        obs = {a: self._obs(i) for i, a in enumerate(self.agents)}
        return obs, {a: {"engine_seed": engine_seed} for a in self.agents}

    def _obs(self, i: int) -> np.ndarray:
        return self.match.observation(self.match.raw[i], self.config.sticky_actions_obs, self._low, self._high)

    def step(self, actions: dict[str, Any]):
        check_agent_names(f"football/{self.config.task} (grf)", self.agents, actions)
        acts = []
        for a in self.possible_agents:
            if a in actions:
                action, _ = base.check_action(f"football/{self.config.task} (grf, {a})", self._act_space, actions[a])
                acts.append(int(action))
            else:
                acts.append(BUILTIN_AI)
        dense, sparse, done, reason = self.match.step(acts)
        terminated = done and reason != "time_limit"
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for i, a in enumerate(self.agents):
            obs[a] = self._obs(i)
            rewards[a] = float(dense[i]) if self.reward_setting == "dense" else sparse
            terms[a], truncs[a] = terminated, done and not terminated
            infos[a] = {"sparse_reward": sparse, "dense_reward": float(dense[i]), "score_reward": sparse}
            if done:
                infos[a].update(_end_info(self.match.raw[i], reason))
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def state(self) -> np.ndarray:
        """The global state: simple115v2 without an active player."""
        return self.match.observation(self.match.raw[0], False, self._low[:OBS_SIZE], self._high[:OBS_SIZE],
                                      active=-1)

    def render(self) -> None:
        return None

    def close(self) -> None:
        match, self.match = getattr(self, "match", None), None
        if match is not None:
            match.close()
