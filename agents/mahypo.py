"""Multi-agent HYPO: HYPO (``agents.hypo``) for a team, on the multi-agent PPO core (``agents.mappo.TeamCore``).

The parts are HYPO's, shared by the agents as MAPPO shares its actor:

* one discriminator ``d(o_i, a_i, log pi_b(a_i|o_i))`` on every agent's transitions (the agent's own
  observation and id: what the actor reads), with HYPO's PU loss: every agent's demo transitions positive,
  every agent's recent transitions unlabeled;
* one guider ``pi_b`` fitted by HYPO's F/G-weighted behaviour cloning on every agent's transitions;
* each agent's policy (the shared actor on its row) pulled toward the guider by HYPO's decaying KL, on
  MAPPO's update (per-agent ratios and advantages, a centralized critic, the team's sparse reward);
* the transitions an agent could not act (``could_act`` False) are in none of them.

Its settings are HYPO's (``HYPOConfig``), so the learner core is the single-agent one.
"""

from __future__ import annotations

from typing import ClassVar

from agents.hypo import HYPO, HYPOConfig
from agents.mappo import TeamCore


class MAHYPO(TeamCore, HYPO):
    """Multi-agent HYPO: a shared PU discriminator and guider over every agent's transitions, on MAPPO."""

    name: ClassVar[str] = "mahypo"
    config_class: ClassVar[type] = HYPOConfig
    metric_names: ClassVar[tuple[str, ...]] = (*HYPO.metric_names, "charts/could_act")
