"""What each domain, task and algorithm runs with by default: one table, a reason per entry.

A run's settings are layered: each config class's defaults, then the entries of this table that match
the run (in table order, later entries winning), then the caller's settings. An entry applies to a
domain (``"*"``: every domain, third-party ones included), optionally only on one task, for one
algorithm, or for one recipe: ``learner`` (the on-policy core every learner on the sparse reward shares,
so a comparison measures the method and not its hyper-parameters) or ``expert`` (the dense-reward
experts' own recipe). A domain shipped outside the harness adds its own entries in ``Domain.presets``;
they come after this table's. Measurements behind the reasons are in each domain's docs page.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

from domains.base import Domain, Preset

ALL = "*"

LEARNER_CORE = (
    Preset("rollout_steps", 512, "HYPO's authors' rollout per env (4,096 steps a batch with 8 envs)", when="learner"),
    Preset("gamma", 0.995, "HYPO's authors' discount", when="learner"),
    Preset("gae_lambda", 0.97, "HYPO's authors' GAE lambda", when="learner"),
    Preset("minibatch_size", 256, "HYPO's authors' minibatch", when="learner"),
    Preset("update_epochs", 10, "HYPO's authors' epochs per update", when="learner"),
    Preset("learning_rate", 3e-4, "HYPO's authors' Adam step size", when="learner"),
    Preset("anneal_lr", False, "a constant rate, as HYPO's authors train", when="learner"),
    Preset("clip_coef", 0.2, "the PPO clip every learner shares", when="learner"),
    Preset("ent_coef", 0.01, "HYPO's authors' entropy bonus", when="learner"),
    Preset("average_action_dims", True, "HYPO's authors' per-dimension ratio, averaged", when="learner"),
    Preset("max_grad_norm", 10.0, "HYPO's authors' gradient clip", when="learner"),
    Preset("norm_adv", True, "advantages normalized per minibatch", when="learner"),
    Preset("hidden", (64, 64), "HYPO's authors' networks", when="learner"),
    Preset("activation", "tanh", "HYPO's authors' networks", when="learner"),
    Preset("log_std_init", 0.0, "Gaussian policies start at std 1", when="learner"),
    Preset("tanh_mean", False, "an unsquashed Gaussian mean for every learner", when="learner"),
    Preset("normalize_obs", True, "running observation statistics, saved with the model", when="learner"),
)
"""The on-policy core every learner on a sparse reward shares (HYPO's authors' numbers); each entry sets
the field in every algorithm config that has it. The dense expert keeps PPO's own defaults."""

TABLE: dict[str, tuple[Preset, ...]] = {
    ALL: LEARNER_CORE,
    "mujoco": (
        Preset("train.total_steps", 2_000_000, "the learners' budget on MuJoCo"),
        Preset("train.total_steps", 3_000_000, "Walker2d's HYPO still rises at 2M; sparse PPO stays at 0 at 3M",
               task="walker2d"),
        Preset("train.total_steps", 50_000, "BC trains offline: gradient steps", algo="bc"),
        Preset("train.total_steps", 1_000_000, "the dense experts' budget", when="expert"),
        Preset("train.total_steps", 5_000_000, "HalfCheetah's expert keeps improving to 5M", task="halfcheetah",
               when="expert"),
        Preset("train.total_steps", 2_000_000, "Ant's expert keeps improving to 2M", task="ant", when="expert"),
        Preset("demos.expert_seed", 1, "HalfCheetah's seed-0 expert settles on a slow gait", task="halfcheetah"),
        Preset("anneal_lr", True, "a decaying rate scores higher on Hopper (not on football or the UAV)",
               when="learner"),
        Preset("nnpu", True, "the non-negative PU loss scores higher on all four tasks", algo="hypo"),
        Preset("train.eval_episodes", 10, "5 episodes swing by several points from start states alone"),
    ),
    "football": (
        Preset("train.total_steps", 1_000_000, "the learners' and the expert's budget on football"),
        Preset("train.total_steps", 20_000, "BC trains offline: gradient steps", algo="bc"),
        Preset("train.total_steps", 20_000, "as bc: gradient steps", algo="mabc"),
        Preset("ent_coef", 0.01, "keeps the 19-way categorical from collapsing early", algo="ppo"),
        Preset("ent_coef", 0.01, "as for ppo: each agent's 19-way categorical (the fair control)", algo="mappo"),
        Preset("eta_steps", 250_000, "HYPO's schedules over the first quarter of the budget", algo="hypo"),
        Preset("kl_steps", 250_000, "HYPO's schedules over the first quarter of the budget", algo="hypo"),
        Preset("eta_steps", 250_000, "as for hypo: the schedules over the first quarter", algo="mahypo"),
        Preset("kl_steps", 250_000, "as for hypo: the schedules over the first quarter", algo="mahypo"),
        Preset("train.eval_episodes", 20, "goals are rare events: 20 episodes an evaluation"),
    ),
    "uav": (
        Preset("train.total_steps", 300_000, "the learners' budget on the UAV"),
        Preset("train.total_steps", 20_000, "BC trains offline: gradient steps", algo="bc"),
        Preset("train.total_steps", 200_000, "the dense expert completes the course from about 40k steps",
               when="expert"),
        Preset("train.eval_every", 10_000, "30 evaluations over the short budget"),
        Preset("eta_steps", 75_000, "HYPO's schedules over the first quarter of the budget", algo="hypo"),
        Preset("kl_steps", 75_000, "HYPO's schedules over the first quarter of the budget", algo="hypo"),
        Preset("train.eval_episodes", 10, "10 courses an evaluation"),
    ),
    "driving": (
        Preset("train.total_steps", 1_000_000, "the learners' budget on driving: HYPO parks from about 500k"),
        Preset("train.total_steps", 20_000, "BC trains offline: gradient steps", algo="bc"),
        Preset("train.total_steps", 2_000_000, "the dense expert parks in 98.5% at 2M, 91% at 1M", when="expert"),
        Preset("train.eval_episodes", 20, "an evaluation is cheap, and 5 fixed starts swung by whole parks"),
    ),
}


def entries(domain: Domain) -> tuple[Preset, ...]:
    """Every preset of ``domain``, in the order they apply."""
    return (*TABLE.get(ALL, ()), *TABLE.get(domain.name, ()), *domain.presets)


def matching(domain: Domain, task: str, algo: str, *, learner_core: bool, expert: bool) -> list[Preset]:
    """The entries that apply to one run (``learner_core``: an online learner on the shared core;
    ``expert``: the dense-reward experts' recipe)."""
    chosen = []
    for preset in entries(domain):
        if preset.task not in (None, task) or preset.algo not in (None, algo):
            continue
        if (preset.when == "learner" and not learner_core) or (preset.when == "expert" and not expert):
            continue
        chosen.append(preset)
    return chosen


def layer(presets: Iterable[Preset], prefix: str | None, fields: Iterable[str] | None = None) -> dict[str, Preset]:
    """The presets of one settings layer by key, the last of each key winning: ``prefix`` ``"train."`` or
    ``"demos."``, or None for the algorithm's (no prefix). An entry for every algorithm (``algo=None``)
    is kept only if ``fields`` (the algorithm config's) has it."""
    names = None if fields is None else set(fields)
    out: dict[str, Preset] = {}
    for preset in presets:
        if prefix is None:
            if "." in preset.key or (preset.algo is None and names is not None and preset.key not in names):
                continue
            out[preset.key] = preset
        elif preset.key.startswith(prefix):
            out[preset.key[len(prefix):]] = preset
    return out


def value(domain: Domain, task: str, key: str, default: Any) -> Any:
    """One ``demos.X`` setting (not tied to an algorithm or recipe)."""
    found = [p for p in entries(domain) if p.key == key and p.task in (None, task) and p.when is None]
    return found[-1].value if found else default


def budget(domain: Domain, task: str, algo: str, *, learner_core: bool, expert: bool) -> int | None:
    """The preset ``train.total_steps`` of one run, or None (the loop's default)."""
    chosen = layer(matching(domain, task, algo, learner_core=learner_core, expert=expert), "train.")
    return chosen["total_steps"].value if "total_steps" in chosen else None


def learner_core_values(algo_config_class: type) -> dict[str, Any]:
    """The shared core restricted to the fields ``algo_config_class`` has (for tests and ``--show-config``)."""
    names = {f.name for f in dataclasses.fields(algo_config_class)}
    return {p.key: p.value for p in LEARNER_CORE if p.key in names}
