"""Football: a small, fast 2D stand-in for Google Research Football's academy.

GRF's terms throughout: pitch x in [-1, 1], y in [-0.42, 0.42], goals at x = +-1 with |y| < 0.044;
0.1 s per step; GRF's speeds; GRF's 19 sticky actions; the ``simple115v2`` observation; academy
episode rules (goal, out of play, change of possession, 400 steps); rewards ``scoring`` (sparse)
and ``scoring,checkpoints`` (dense).

* :mod:`domains.football.core`: the PettingZoo ``ParallelEnv`` (one agent per left player);
* :mod:`domains.football.env`: the Gymnasium single-player view (what ``DOMAIN`` builds);
* :mod:`domains.football.sim`: the simulator; :mod:`domains.football.config`: the knobs;
* :mod:`domains.football.render`: frames and ``save_episode_animation``;
* :mod:`domains.football.heuristic`: a scripted "run at goal and shoot" policy.

Benchmark difficulty: GRF's rules and rewards are untouched; only the knobs of
:class:`~domains.football.config.FootballConfig` differ, as each task's ``kwargs``:

* ``breakthrough``: the carrier kicks off further back (``attack_x`` -0.3), the keeper saves a
  reachable slow ball with probability 0.75 and shots lose accuracy beyond 8 m, so a random policy
  almost never scores while a carrier who gets within 8 m finishes cleanly;
* ``3v1``: GRF's academy_3_vs_1_with_keeper layout with a keeper that saves every reachable ball up to
  18 m/s and shots less accurate with distance, so long random shots no longer beat the keeper.

The settings tried and the goal rates measured for each: docs/football.md, "Why these settings".
"""

from __future__ import annotations

from domains.base import Domain, Task
from domains.football.config import FootballConfig, make_config
from domains.football.core import FootballParallelEnv, parallel_env
from domains.football.env import FootballEnv, make_env
from domains.football.render import render_frame, save_episode_animation

__all__ = [
    "DOMAIN", "FootballConfig", "FootballEnv", "FootballParallelEnv", "make_config", "make_env",
    "parallel_env", "render_frame", "save_episode_animation",
]


def _task(name: str, env_name: str, description: str, *, multi_agent: bool = False, **config) -> Task:
    return Task(
        name=name,
        env_name=env_name,
        entry_point="domains.football.core:parallel_env" if multi_agent else "domains.football.env:make_env",
        description=description,
        max_episode_steps=None,  # the env applies GRF's 400-step limit itself
        kwargs=config,
        references=None,  # measured references ship with the harness's data
        config_class=FootballConfig,
        config_factory=make_config,
        multi_agent=multi_agent,
    )


BREAKTHROUGH = {"task": "breakthrough", "keeper_save_prob": 0.75, "attack_x": -0.3, "shot_noise_per_m": 0.02,
                "shot_clean_distance": 8.0}
THREE_V_ONE = {"task": "3v1", "keeper_save_prob": 1.0, "keeper_save_full_speed": 18.0,
               "keeper_save_zero_speed": 30.0, "shot_noise_per_m": 0.01}
ATTACKERS = (1, 2, 3)
"""The multi-agent tasks' agents: the three attackers (the keeper is scripted)."""


DOMAIN = Domain(
    name="football",
    description="2D football in GRF's terms: break a defensive line and score (scoring / scoring,checkpoints)",
    tasks={
        "breakthrough": _task(
            "breakthrough", "FootballBreakthrough",
            "3 attackers vs a line of 4 defenders and a keeper; GRF scoring reward", **BREAKTHROUGH,
        ),
        "3v1": _task("3v1", "Football3v1", "academy_3_vs_1_with_keeper layout; GRF scoring reward", **THREE_V_ONE),
        "breakthrough-ma": _task(
            "breakthrough-ma", "FootballBreakthroughMA",
            "breakthrough with the three attackers as agents (PettingZoo); the team's scoring reward",
            multi_agent=True, agent_players=ATTACKERS, **BREAKTHROUGH,
        ),
        "3v1-ma": _task(
            "3v1-ma", "Football3v1MA",
            "3v1 with the three attackers as agents (PettingZoo); the team's scoring reward",
            multi_agent=True, agent_players=ATTACKERS, **THREE_V_ONE,
        ),
    },
    default_task="breakthrough",
    simulator_packages=("numpy", "gymnasium"),
)
