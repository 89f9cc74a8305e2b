"""Behaviour cloning per agent: BC (``agents.bc``) for a team.

One actor shared by the agents (their own observation and id as input, ``agents.mappo.TeamCore``), fitted
by maximum likelihood to every agent's demo actions, leaving out the steps an agent could not act.
Offline, as BC is.
"""

from __future__ import annotations

from typing import ClassVar

from agents.bc import BC, BCConfig
from agents.mappo import TeamCore


class MABC(TeamCore, BC):
    """Behaviour cloning of every agent's demo actions with one shared actor (offline)."""

    name: ClassVar[str] = "mabc"
    config_class: ClassVar[type] = BCConfig
