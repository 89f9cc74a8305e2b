"""The football core: a PettingZoo ``ParallelEnv`` with one agent per left-team player.

Agent ``player_i`` drives left player i (``player_0`` is the keeper) with GRF's 19 actions; the
agents are the players ``agent_players`` names (default: every left player), the others and an agent
missing from the actions dict play the scripted teammate policy. Each agent observes simple115v2 with
its own index in the active-player one-hot (plus its sticky bits if enabled); rewards are GRF's per
controlled player: ``scoring`` (sparse, the team's) or ``scoring,checkpoints`` (dense, each agent
collecting its own checkpoints while it holds the ball). ``info["could_act"]`` is False on the steps
that moved the agent's player regardless of its action (the wait after the reset, down after a slide,
running onto a pass in flight): what imitation should not learn from.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from domains.base import DomainError, check_action, check_agent_names, check_reward_setting
from domains.football.config import FootballConfig, make_config, resolve_config
from domains.football.render import render_frame
from domains.football.sim import N_ACTIONS, OBS_ACTIVE, OBS_SIZE, STICKY_SIZE, FootballSim, checkpoint_reward


def observation_space(config: FootballConfig) -> spaces.Box:
    """simple115v2 (+ 10 sticky bits): values in [-1.5, 1.5], ball height (index 90) up to 50 m."""
    n = OBS_SIZE + (STICKY_SIZE if config.sticky_actions_obs else 0)
    low = np.full(n, -1.5, dtype=np.float32)
    high = np.full(n, 1.5, dtype=np.float32)
    high[90] = 50.0
    return spaces.Box(low=low, high=high, dtype=np.float32)


def build_obs(sim: FootballSim, base: list[float], active: int, sticky: bool,
              low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """One player's observation from the shared base values."""
    base[OBS_ACTIVE + active] = 1.0
    values = base + sim.sticky_bits(sim.left[active]) if sticky else base
    obs = np.array(values, dtype=np.float32)  # inside the bounds by construction (see sim)
    base[OBS_ACTIVE + active] = 0.0
    return obs


class FootballParallelEnv(ParallelEnv):
    """GRF-style academy football, every left-team player an agent (or those ``agent_players`` names).

    ``step`` takes a dict from live agents to actions in ``Discrete(19)``; an agent left out plays the scripted
    teammate policy that step (its ``could_act`` is False). Anything else (not a dict, a name that is no live
    agent, an action out of range or not an integer, a step after the episode ended) is one ``DomainError``.
    """

    metadata = {"name": "football_v0", "render_modes": ["rgb_array"], "render_fps": 10,
                "is_parallelizable": True}

    def __init__(self, reward: str = "sparse", render_mode: str | None = None,
                 config: FootballConfig | None = None, **kwargs: Any) -> None:
        check_reward_setting(reward)
        config = resolve_config(config, kwargs)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DomainError(f"unknown render_mode {render_mode!r} (valid: rgb_array)")
        if config.backend != "standin":
            raise DomainError(f"FootballParallelEnv is the stand-in; parallel_env builds backend={config.backend!r}")
        self.config = config
        self.reward_setting = reward
        self.render_mode = render_mode
        self.sim = FootballSim(config)
        self.players = list(config.agent_players) if config.agent_players is not None else list(range(self.sim.n_left))
        """The left player each agent drives, in ``possible_agents`` order."""
        self.possible_agents = [f"player_{i}" for i in self.players]
        self.agents: list[str] = []
        self._obs_space = observation_space(config)
        self._act_space = spaces.Discrete(N_ACTIONS)
        self._low, self._high = self._obs_space.low, self._obs_space.high
        self.state_space = spaces.Box(self._low[:OBS_SIZE], self._high[:OBS_SIZE], dtype=np.float32)
        """What :meth:`state` returns (PettingZoo's ``state_space``)."""
        self._np_random: np.random.Generator | None = None
        self._collected = [0] * len(self.players)

    def observation_space(self, agent: str) -> spaces.Box:
        """The same Box object for every agent (PettingZoo requires the identical object)."""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Discrete:
        """The same Discrete(19) object for every agent."""
        return self._act_space

    def _seed_sim(self, seed: int | None) -> None:
        if seed is not None or self._np_random is None:
            self._np_random, _ = seeding.np_random(seed)
        self.sim.reset(int(self._np_random.integers(0, 2**62)))

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._seed_sim(seed)
        self.agents = list(self.possible_agents)
        self._collected = [0] * len(self.players)
        base = self.sim.observation_base()
        obs = {a: self._obs(base, i) for a, i in zip(self.agents, self.players, strict=True)}
        infos: dict[str, dict] = {a: {} for a in self.agents}
        return obs, infos

    def _obs(self, base: list[float], i: int) -> np.ndarray:
        return build_obs(self.sim, base, i, self.config.sticky_actions_obs, self._low, self._high)

    def step(self, actions: dict[str, Any]):
        sim = self.sim
        check_agent_names(f"football/{self.config.task}", self.agents, actions)
        acts: list[int | None] = [None] * sim.n_left
        for a, i in zip(self.possible_agents, self.players, strict=True):
            if a in actions:  # an agent left out plays the scripted teammate policy
                action, _ = check_action(f"football/{self.config.task} ({a})", self._act_space, actions[a])
                acts[i] = int(action)
        sim.step(acts)
        base = sim.observation_base()
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        done = sim.terminated or sim.truncated
        for k, (a, i) in enumerate(zip(self.agents, self.players, strict=True)):
            sparse = float(sim.scored)
            bonus, self._collected[k] = checkpoint_reward(sim, self._collected[k], i, sim.scored)
            dense = sparse + bonus
            obs[a] = self._obs(base, i)
            rewards[a] = dense if self.reward_setting == "dense" else sparse
            terms[a] = sim.terminated
            truncs[a] = sim.truncated
            info = {"sparse_reward": sparse, "dense_reward": dense, "score_reward": sparse,
                    "could_act": acts[i] is not None and not sim.uncontrolled[i]}
            if done:
                info["is_success"] = bool(sim.scored == 1)
                info["end_reason"] = sim.end_reason
            infos[a] = info
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return render_frame(self.sim)

    def state(self) -> np.ndarray:
        """The global state: simple115v2 without an active player."""
        return np.clip(np.array(self.sim.observation_base()[:OBS_SIZE], dtype=np.float32),
                       self._low[:OBS_SIZE], self._high[:OBS_SIZE])

    def close(self) -> None:
        pass

    # The harness's optional exact-resume hook (domains.base.SIM_STATE_HOOKS), as plain data.
    def get_sim_state(self) -> dict[str, Any]:
        """The simulator's match state, the reset RNG, the live agents and the checkpoints each collected."""
        rng = None if self._np_random is None else self._np_random.bit_generator.state
        return {"sim": self.sim.get_state(), "rng": rng, "agents": list(self.agents),
                "collected": list(self._collected)}

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_sim_state` returned."""
        self.sim.set_state(state["sim"])
        if state["rng"] is not None:
            if self._np_random is None:
                self._np_random, _ = seeding.np_random(0)
            self._np_random.bit_generator.state = state["rng"]
        self.agents = [str(a) for a in state["agents"]]
        self._collected = [int(c) for c in state["collected"]]


def parallel_env(task: str = "breakthrough", reward: str = "sparse", render_mode: str | None = None,
                 **config: Any) -> ParallelEnv:
    """PettingZoo-style constructor of the football core (``backend="grf"``: on the real GRF engine)."""
    cfg = make_config(task=task, **config)
    if cfg.backend == "grf":
        from domains.football.grf import GRFParallelEnv  # only this backend needs gfootball

        return GRFParallelEnv(reward=reward, render_mode=render_mode, config=cfg)
    return FootballParallelEnv(reward=reward, render_mode=render_mode, config=cfg)
