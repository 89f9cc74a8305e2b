"""Multi-agent HYPO: HYPO (``agents.hypo``) for a team, on the multi-agent PPO core (``agents.mappo.TeamCore``).

The parts are HYPO's, shared by the agents as MAPPO shares its actor:

* one discriminator ``d(o_i, a_i, log pi_b(a_i|o_i))`` on every agent's transitions (the agent's own
  observation and id: what the actor reads), with HYPO's PU loss: every agent's demo transitions positive,
  every agent's recent transitions unlabeled;
* one guider ``pi_b`` fitted by HYPO's F/G-weighted behaviour cloning on every agent's transitions;
* each agent's policy (the shared actor on its row) pulled toward the guider by HYPO's decaying KL, on
  MAPPO's update (per-agent ratios and advantages, a centralized critic, the team's sparse reward);
* the transitions an agent could not act (``could_act`` False) are in none of them.

The switch ``disc_kind=joint`` makes the discriminator one over the whole step instead: every agent's
observation, action and ``log pi_b`` (an agent that could not act contributes zeros), a step of the demos
positive and a step of the agent's unlabeled; each agent's row of a step then takes that step's weight in
the guider's BC, and the guider's term of a step is its agents' mean ``-log pi_b``. Its settings are
HYPO's (``HYPOConfig``) and the switch, so the learner core is the single-agent one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from torch import nn

from agents.base import setting
from agents.hypo import HYPO, HYPOConfig
from agents.mappo import COULD_ACT, TeamCore
from agents.nets import mlp
from agents.rollout import Demonstrations, Rollout

DISC_KINDS = ("agent", "joint")
NO_ACTION = -1.0
"""A joint sample's action of an agent that could not act (its one-hot and log-probability are zeros)."""


@dataclass
class MAHYPOConfig(HYPOConfig):
    """HYPO's settings, and which discriminator the team has."""

    disc_kind: str = setting("agent", choices=DISC_KINDS)
    """``agent``: one discriminator on each agent's transition, shared; ``joint``: one on the whole step."""


class JointDiscriminator(nn.Module):
    """``d(o_1..o_n, a_1..a_n, log pi_b(a_i|o_i) for each i)`` as a logit, for a team's step."""

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, hidden: tuple[int, ...]):
        super().__init__()
        self.n_actions = n_actions
        self.net = mlp(n_agents * (obs_dim + n_actions + 1), hidden, 1, "tanh", out_gain=1.0)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor, log_pb: torch.Tensor) -> torch.Tensor:
        """``obs [B, n, obs_dim]``, ``actions [B, n]`` (``NO_ACTION`` where an agent could not act),
        ``log_pb [B, n]``."""
        acted = (actions >= 0).float()
        one_hot = nn.functional.one_hot(actions.clamp(min=0).long(), self.n_actions).float() * acted[..., None]
        x = torch.cat([obs, one_hot, (log_pb * acted)[..., None]], -1)
        return self.net(x.reshape(x.shape[0], -1)).squeeze(-1)


class MAHYPO(TeamCore, HYPO):
    """Multi-agent HYPO: a shared PU discriminator and guider over every agent's transitions, on MAPPO."""

    name: ClassVar[str] = "mahypo"
    config_class: ClassVar[type] = MAHYPOConfig
    metric_names: ClassVar[tuple[str, ...]] = (*HYPO.metric_names, "charts/could_act")

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if self.joint:
            lay = self.layout
            self.disc = JointDiscriminator(lay.n_agents, self.actor_input_dim, int(self.action_space.n),
                                           self.config.disc_hidden)
            self.disc_optimizer = type(self.disc_optimizer)(list(self.disc.parameters()), self.config.disc_lr)

    @property
    def joint(self) -> bool:
        return getattr(self.config, "disc_kind", "agent") == "joint"  # a plain HYPOConfig: the shared one

    # ---------------------------------------------------------------- samples: rows, or whole steps
    def demo_tensors(self, demos: Demonstrations) -> tuple[torch.Tensor, torch.Tensor]:
        if not self.joint:
            return super().demo_tensors(demos)
        super().demo_tensors(demos)  # the same checks
        could = torch.as_tensor(np.asarray(demos.could_act, dtype=bool))
        keep = could.any(1)
        actions = torch.where(could, torch.as_tensor(demos.actions, dtype=torch.float32), torch.tensor(NO_ACTION))
        return torch.as_tensor(demos.observations, dtype=torch.float32)[keep], actions[keep]

    def agent_transitions(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, int]:
        if not self.joint:
            return super().agent_transitions(rollout)
        k, width = self.layout.n_agents, self.layout.row_width
        could = rollout.extras[COULD_ACT].reshape(-1, k) > 0.5
        keep = could.any(1)
        actions = torch.where(could, rollout.env_actions.reshape(-1, k), torch.tensor(NO_ACTION))
        return rollout.obs.reshape(-1, k, width)[keep], actions[keep], rollout.num_steps * rollout.num_envs

    def _step_log_pb(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``log pi_b(a_i|o_i)`` of each agent of a batch of steps, ``[B, n]`` (a NO_ACTION scored as action 0)."""
        b, k = actions.shape
        dist = self.guider(obs.reshape(b * k, -1))
        return dist.log_prob(actions.clamp(min=0).reshape(-1)).reshape(b, k)

    def _disc_logits(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        if not self.joint:
            return super()._disc_logits(obs, actions)
        with torch.no_grad():
            log_pb = self._step_log_pb(obs, actions).clamp(min=-20.0)  # as HYPO's log_prob_features
        return self.disc(obs, actions, log_pb)

    def _guider_nll(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        if not self.joint:
            return super()._guider_nll(obs, actions)
        acted = (actions >= 0).float()
        return -(self._step_log_pb(obs, actions) * acted).sum(1) / acted.sum(1).clamp(min=1.0)
