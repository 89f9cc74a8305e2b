"""The ``breakthrough`` task as a GRF scenario: the stand-in's layout under GRF's academy rules.

Three attackers (a carrier and two wingers, with their keeper) against a line of defenders and a
keeper; the episode ends on a goal, the ball out of play or a change of possession, or after
``max_steps`` steps (400). GRF's built-in AI plays everyone the agent does not control.

GRF gives the right team's positions in its own frame (it attacks toward its x = +1, its y mirrored),
so the stand-in's global coordinates are turned by 180 degrees here. GRF gives the ball to the team
nearest to it; as in ``academy_3_vs_1_with_keeper`` the ball starts 0.02 ahead of the carrier.
"""

from __future__ import annotations

from typing import Any

from domains.football.config import FootballConfig, Layout

BALL_AHEAD = 0.02
"""x (GRF units) of the kick-off ball ahead of the carrier (GRF's academy_3_vs_1_with_keeper: 0.62 vs 0.6)."""


def default_config() -> FootballConfig:
    """The breakthrough task's settings (its kwargs in :data:`domains.football.DOMAIN`)."""
    from domains.football import DOMAIN  # the task's kwargs live with the domain

    return DOMAIN.task("breakthrough").config()


def build_scenario(builder: Any, layout: Layout | None = None, max_steps: int = 400) -> None:
    """GRF's scenario entry point (GRF calls it with its ``Scenario`` builder only: the task's layout)."""
    # GRF's own names: a scenario module is imported by GRF, which is installed when this runs.
    from gfootball.scenarios import (
        Team,
        e_PlayerRole_CB,
        e_PlayerRole_CM,
        e_PlayerRole_GK,
        e_PlayerRole_LB,
        e_PlayerRole_RB,
    )

    layout = default_config().layout() if layout is None else layout
    cfg = builder.config()
    cfg.game_duration = max_steps
    cfg.deterministic = False
    cfg.offsides = False
    cfg.end_episode_on_score = True
    cfg.end_episode_on_out_of_play = True
    cfg.end_episode_on_possession_change = True
    cx, cy = layout.left[layout.carrier]
    builder.SetBallPosition(cx + BALL_AHEAD, cy)

    builder.SetTeam(Team.e_Left)
    for i, (x, y) in enumerate(layout.left):
        builder.AddPlayer(x, y, e_PlayerRole_GK if i == 0 else e_PlayerRole_CM)  # attackers: CM, as GRF's 3v1

    builder.SetTeam(Team.e_Right)
    defenders = layout.right[1:]
    # a back four's roles when the line has four or more (outermost: full backs), centre backs otherwise
    by_own_y = sorted(range(len(defenders)), key=lambda k: -defenders[k][1])  # own y = -global y
    full_backs = {by_own_y[0]: e_PlayerRole_LB, by_own_y[-1]: e_PlayerRole_RB} if len(defenders) >= 4 else {}
    for i, (x, y) in enumerate(layout.right):
        role = e_PlayerRole_GK if i == 0 else full_backs.get(i - 1, e_PlayerRole_CB)
        builder.AddPlayer(-x, -y, role)
