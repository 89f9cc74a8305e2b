"""MA-GAIL with a decentralized discriminator (Song et al., 2018): GAIL (``agents.gail``) for a team.

One discriminator ``D(o_i, a_i)`` shared by the agents (the agent's own observation and id: what the
actor reads), trained on every agent's demo transitions against every agent's rollout transitions; each
agent's reward is its own ``-log(1 - D(o_i, a_i))`` (0 on a step it could not act), on MAPPO's update
(``agents.mappo.TeamCore``). MA-GAIL's other two discriminator kinds (centralized, single joint) are not
built here.
"""

from __future__ import annotations

from typing import ClassVar

from agents.gail import GAIL, GAILConfig
from agents.mappo import TeamCore


class MAGAIL(TeamCore, GAIL):
    """MA-GAIL: MAPPO on each agent's reward from a shared decentralized discriminator D(o_i, a_i)."""

    name: ClassVar[str] = "magail"
    config_class: ClassVar[type] = GAILConfig
    metric_names: ClassVar[tuple[str, ...]] = (*GAIL.metric_names, "charts/could_act")
