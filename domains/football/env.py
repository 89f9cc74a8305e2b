"""The Gymnasium single-player view of the football core (GRF's single-agent mode).

The agent drives the *active* player: the ball carrier when the left team has the ball, else the
intended receiver of a pass in flight, else the left player nearest the ball. Sticky action state
belongs to the controller and carries over when the active player changes. The other left players
follow the scripted teammate policy. Observation: simple115v2 (+ sticky bits); action:
``Discrete(19)`` in GRF's order; reward: ``scoring`` (sparse) or ``scoring,checkpoints`` (dense).
The env ends episodes itself (GRF academy rules) and truncates at ``max_steps``.
:func:`make_env` builds the real GRF engine's env instead with ``backend="grf"`` (:mod:`domains.football.grf`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from domains import base
from domains.base import DomainError, check_reward_setting
from domains.football.config import make_config
from domains.football.core import FootballParallelEnv, build_obs
from domains.football.render import render_frame
from domains.football.sim import checkpoint_reward


class FootballEnv(gym.Env):
    """One controlled left player (the active one), scripted teammates and opponents."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, reward: str = "sparse", render_mode: str | None = None, **config: Any) -> None:
        check_reward_setting(reward)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DomainError(f"unknown render_mode {render_mode!r} (valid: rgb_array)")
        self.config = make_config(**config)
        if self.config.backend != "standin":
            raise DomainError(f"FootballEnv is the stand-in; make_env builds backend={self.config.backend!r}")
        self.reward_setting = reward
        self.render_mode = render_mode
        self.core = FootballParallelEnv(reward=reward, config=self.config)
        self.sim = self.core.sim
        self.observation_space = self.core.observation_space(self.core.possible_agents[0])
        self.action_space = gym.spaces.Discrete(19)
        self._low, self._high = self.observation_space.low, self.observation_space.high
        self._sticky = self.config.sticky_actions_obs
        self._actions: list[int | None] = [None] * self.sim.n_left
        self.active = self.sim.layout.carrier
        self._collected = 0
        self.task_name = f"football/{self.config.task}"
        """What a refused action's DomainError names."""

    def _pick_active(self) -> int:
        sim = self.sim
        if sim.owner is not None and sim.owner_team == 0:
            return sim.owner.index
        if sim.receiver is not None and sim.receiver.team == 0:
            return sim.receiver.index
        return sim.nearest_left_to_ball()

    def _switch_active(self, new: int) -> None:
        if new != self.active:  # the controller's sticky state follows it to the new player
            old, p = self.sim.left[self.active], self.sim.left[new]
            p.direction, p.sprint, p.dribble = old.direction, old.sprint, old.dribble
            self.active = new

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.sim.reset(int(self.np_random.integers(0, 2**62)))
        self.active = 0 if self.config.keeper_active_at_reset else self._pick_active()
        self._collected = 0
        obs = build_obs(self.sim, self.sim.observation_base(), self.active, self._sticky, self._low, self._high)
        return obs, {"active": self.active}

    def step(self, action):
        sim = self.sim
        acts = self._actions
        action, _ = base.check_action(self.task_name, self.action_space, action)  # Discrete: never clipped
        acts[self.active] = int(action)
        sim.step(acts)
        acts[self.active] = None
        self._switch_active(self._pick_active())
        sparse = float(sim.scored)
        bonus, self._collected = checkpoint_reward(sim, self._collected, self.active, sim.scored)
        dense = sparse + bonus
        obs = build_obs(sim, sim.observation_base(), self.active, self._sticky, self._low, self._high)
        terminated, truncated = sim.terminated, sim.truncated
        info: dict[str, Any] = {"sparse_reward": sparse, "dense_reward": dense, "score_reward": sparse,
                                "active": self.active, base.ACTION_CLIP_COUNT: 0}
        if terminated or truncated:
            info["is_success"] = bool(sim.scored == 1)
            info["end_reason"] = sim.end_reason
        reward = dense if self.reward_setting == "dense" else sparse
        return obs, reward, terminated, truncated, info

    # The harness's optional exact-resume hook (domains.base.SIM_STATE_HOOKS), as plain data.
    def get_sim_state(self) -> dict[str, Any]:
        """The simulator's match state, the reset RNG, the active player and the checkpoints collected."""
        return {"sim": self.sim.get_state(), "rng": self.np_random.bit_generator.state,
                "active": self.active, "collected": self._collected}

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_sim_state` returned."""
        self.sim.set_state(state["sim"])
        self.np_random.bit_generator.state = state["rng"]
        self.active, self._collected = int(state["active"]), int(state["collected"])

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return render_frame(self.sim, active=self.active)

    def close(self) -> None:
        pass


def make_env(task: str = "breakthrough", reward: str = "sparse", render_mode: str | None = None,
             **config: Any) -> gym.Env:
    """Entry point Gymnasium calls for ``hypo_bench/Football<Task>-v0`` (either backend)."""
    if config.get("backend") == "grf":
        from domains.football.grf import GRFFootballEnv  # only this backend needs gfootball

        return GRFFootballEnv(reward=reward, render_mode=render_mode, task=task, **config)
    return FootballEnv(reward=reward, render_mode=render_mode, task=task, **config)
