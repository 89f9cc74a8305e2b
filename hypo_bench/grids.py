"""Grids of runs: what a sweep runs, before anything runs.

A grid is domains/tasks x algorithms x seeds x demo settings (dataset paths, episode counts) x the
values of ``vary`` (every combination), with ``settings`` shared by all. :func:`expand` makes one
:class:`RunSpec` per run and :func:`validate` plans each (so a setting is typed and checked as on the
command line) before the sweep starts. ``PRESETS`` are the named grids of ``--preset``.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import TYPE_CHECKING, Any

from hypo_bench import registry as reg
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import folder_name, run_id

if TYPE_CHECKING:  # plan imports the training stack; a sweep's parent process does not need it
    from hypo_bench.plan import Plan

GRID_KEYS = {"tasks", "algos", "seeds", "steps", "settings", "task_settings", "vary", "demos", "demo_episodes", "out",
             "retries"}

MAX_SEEDS = 10_000
"""The largest seed count a grid may give (a larger one is a typo, and would be built as a list first)."""

PRESETS: dict[str, dict[str, Any]] = {
    # HYPO against its sparse-PPO control on the fast domains at short budgets (sized for a two-core machine).
    "quick": {"tasks": ["uav/corridor", "mujoco/hopper"], "algos": ["hypo", "ppo"], "seeds": [0, 1, 2],
              "steps": 300_000, "task_settings": {"uav/corridor": {"env.backend": "kinematic"}},
              "out": "runs/quick"},
    # The paper's MuJoCo grid (Figure 4), at the paper's 6M-step budget: for a cluster.
    "paper-mujoco": {"tasks": ["mujoco/hopper", "mujoco/walker2d", "mujoco/halfcheetah", "mujoco/ant"],
                     "algos": ["hypo", "ppo", "bc", "gail", "pofd", "logo"], "seeds": list(range(10)),
                     "steps": 6_000_000, "out": "runs/paper-mujoco"},
    # HYPO and its sparse-PPO control at the paper's budgets (Figure 4: Hopper and Ant 6M, Walker2d and
    # HalfCheetah 10M), three seeds; HYPO's schedules stay at 500k steps, as in the authors' code. HalfCheetah
    # at the authors' own 2 m levels as well:
    #   python -m hypo_bench.sweep --preset paper-budgets --tasks mujoco/halfcheetah --set env.level_size=2
    "paper-budgets": {"tasks": ["mujoco/hopper", "mujoco/walker2d", "mujoco/halfcheetah", "mujoco/ant"],
                      "algos": ["hypo", "ppo"], "seeds": [0, 1, 2],
                      "task_settings": {"mujoco/hopper": {"train.total_steps": 6_000_000},
                                        "mujoco/ant": {"train.total_steps": 6_000_000},
                                        "mujoco/walker2d": {"train.total_steps": 10_000_000},
                                        "mujoco/halfcheetah": {"train.total_steps": 10_000_000}},
                      "out": "runs/paper-budgets"},
    # The MuJoCo suite (docs/results.md): HYPO against its sparse-PPO control, each task at its own budget
    # (Walker2d 3M, the others 2M). Hopper's HYPO row has seeds 3 and 4 too:
    #   python -m hypo_bench.sweep --preset mujoco-suite --tasks mujoco/hopper --algos hypo --seeds 3,4
    "mujoco-suite": {"tasks": ["mujoco/hopper", "mujoco/walker2d", "mujoco/halfcheetah", "mujoco/ant"],
                     "algos": ["hypo", "ppo"], "seeds": [0, 1, 2], "out": "runs/readme"},
    # The baselines (docs/results.md): every algorithm on Hopper, football and the UAV at their budgets
    # (the same root as the suite: the Hopper runs both tables share run once).
    "baselines": {"tasks": ["mujoco/hopper", "football/breakthrough", "uav/corridor"],
                  "algos": ["hypo", "ppo", "bc", "gail", "pofd", "logo"], "seeds": [0, 1, 2],
                  "out": "runs/readme"},
    # HYPO's own learner core (hypo_bench.presets.LEARNER_CORE, MuJoCo's decaying rate, the learners' budget)
    # trained by PPO on the dense reward: how far the learner HYPO drives gets when told everything
    # (docs/results.md's dense-core table). `--reward dense` alone would train the experts' recipe;
    # `train.recipe=learner` keeps the core.
    "dense-core": {"tasks": ["mujoco/halfcheetah", "mujoco/hopper", "mujoco/ant"], "algos": ["ppo"],
                   "seeds": [0, 1, 2], "settings": {"train.reward": "dense", "train.recipe": "learner"},
                   "out": "runs/densecore"},
    # The demo count and quality study (Figure 5) on Hopper: HYPO, GAIL and LOGO from 1, 5, 10 and 20
    # episodes of partial experts at 10, 25 and 50 normalized, all from one expert run; make the data first:
    #   python -m hypo_bench.demos --domain mujoco --task hopper --expert-run RUN --qualities 10,25,50 \
    #       --episodes 20 --out data/study
    "demo-study": {"tasks": ["mujoco/hopper"], "algos": ["hypo", "gail", "logo"], "seeds": [0],
                   "demos": [f"data/study/mujoco/hopper/quality={q}/demos" for q in (10, 25, 50)],
                   "demo_episodes": [1, 5, 10, 20], "out": "runs/demo-study"},
    # Multi-agent football (docs/multiagent.md): multi-agent HYPO against its baselines on the shipped demos, 1M
    # joint steps. HYPO's seeds 3-4 and the joint discriminator go into the same folder:
    #   python -m hypo_bench.sweep --preset multiagent --algos mahypo --seeds 3,4
    #   python -m hypo_bench.sweep --preset multiagent --algos mahypo --set disc_kind=joint
    "multiagent": {"tasks": ["football/breakthrough-ma"], "algos": ["mahypo", "mappo", "magail", "mabc"],
                   "seeds": [0, 1, 2], "out": "runs/multiagent"},
}


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a grid."""

    domain: str
    task: str
    algo: str
    seed: int
    settings: tuple[tuple[str, Any], ...] = ()
    """The run's own settings layer (``train.X``, ``env.X``, algorithm fields), sorted by key."""
    demos: str | None = None
    demo_episodes: int | None = None

    @property
    def name(self) -> str:
        """The run folder's name, as :meth:`hypo_bench.plan.Plan.folder_name` gives it."""
        return folder_name(self.domain, self.task, self.algo, self.seed,
                           run_id(dict(self.settings), self.demos, self.demo_episodes))

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "settings": [list(kv) for kv in self.settings]}

    def plan(self) -> Plan:
        """The run's :class:`hypo_bench.plan.Plan`: its settings layer, its seed, no progress bar (a
        sweep prints its own progress line)."""
        from hypo_bench.plan import make_plan

        return make_plan(self.domain, self.task, self.algo,
                         settings={**dict(self.settings), "train.seed": self.seed, "train.progress": False},
                         demos=self.demos, demo_episodes=self.demo_episodes)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RunSpec:
        return cls(**{**data, "settings": tuple(tuple(kv) for kv in data["settings"])})


# ------------------------------------------------------------------------------------------ the grid
def _as_list(value: Any) -> list[Any]:
    return list(value) if isinstance(value, list | tuple) else [value]


def expand(grid: dict[str, Any]) -> list[RunSpec]:
    """Every run of ``grid`` (keys as in a grid file), in a fixed order."""
    unknown = sorted(set(grid) - GRID_KEYS)
    if unknown:
        raise HarnessError(f"unknown grid key(s) {', '.join(map(repr, unknown))} "
                           f"(valid: {', '.join(sorted(GRID_KEYS))})")
    tasks, algos = _as_list(grid.get("tasks") or []), _as_list(grid.get("algos") or ["hypo"])
    if not tasks:
        raise HarnessError("the grid names no tasks (tasks = [\"mujoco/hopper\", ...])")
    seeds = grid.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds > MAX_SEEDS:
        raise HarnessError(f"grid key 'seeds' asks for {seeds:,} seeds: at most {MAX_SEEDS:,} (a list names seeds)")
    seeds = list(range(seeds)) if isinstance(seeds, int) and not isinstance(seeds, bool) else _as_list(seeds)
    if not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds):
        raise HarnessError(f"grid key 'seeds' must be a count or a list of integers, got {grid.get('seeds')!r}")
    if not seeds:
        # A count of 0 is what `--seeds 0` says; a sweep of no runs that exits 0 hides the mistake.
        raise HarnessError(f"grid key 'seeds' gives no seeds ({grid.get('seeds')!r}): a count is how many "
                           "(seeds = 1: seed 0 alone), a list names them (seeds = [0, 4]; --seeds 0,4)")
    shared = dict(grid.get("settings") or {})
    if not isinstance(shared, dict) or not isinstance(grid.get("vary") or {}, dict):
        raise HarnessError("grid keys 'settings' and 'vary' must be tables (key = value)")
    if grid.get("steps") is not None:
        shared["train.total_steps"] = grid["steps"]
    vary = {k: _as_list(v) for k, v in (grid.get("vary") or {}).items()}
    demos = _as_list(grid.get("demos")) if grid.get("demos") is not None else [None]
    episodes = _as_list(grid.get("demo_episodes")) if grid.get("demo_episodes") is not None else [None]
    if not all(isinstance(d, str) for d in demos if d is not None):
        raise HarnessError(f"grid key 'demos' must be a dataset path or a list of them, got {grid.get('demos')!r}")
    if not all(isinstance(n, int) and not isinstance(n, bool) for n in episodes if n is not None):
        raise HarnessError("grid key 'demo_episodes' must be a count or a list of counts, "
                           f"got {grid.get('demo_episodes')!r}")
    specs = []
    per_task = grid.get("task_settings") or {}
    if not isinstance(per_task, dict) or not all(isinstance(v, dict) for v in per_task.values()):
        raise HarnessError("grid key 'task_settings' must map a task to a table of settings")
    for task_ref in tasks:
        domain_name, _, task_name = str(task_ref).partition("/")
        domain = reg.get_domain(domain_name)
        task = reg.get_task(domain, task_name or None).name
        own = {**per_task.get(domain.name, {}), **per_task.get(f"{domain.name}/{task}", {})}
        for algo, combo, demo, n in itertools.product(algos, itertools.product(*vary.values()), demos, episodes):
            settings = {**shared, **own, **dict(zip(vary, combo, strict=True))}
            for key, value in settings.items():
                if not isinstance(value, str | int | float | bool):  # a run's settings are one value each
                    raise HarnessError(f"grid setting {key!r} must be a number, string or boolean, got {value!r} "
                                       "(several values to sweep over go in vary)")
            for seed in seeds:
                specs.append(RunSpec(domain.name, task, str(algo), int(seed), tuple(sorted(settings.items())),
                                     demo, n))
    return specs


def validate(specs: list[RunSpec]) -> None:
    """Plan the first seed of every distinct configuration: unknown keys, wrong types, missing demos
    fail here, before anything runs."""
    seen = set()
    for spec in specs:
        key = dataclasses.replace(spec, seed=0)
        if key in seen:
            continue
        seen.add(key)
        try:
            spec.plan()
        except HarnessError as exc:
            raise HarnessError(f"grid run {spec.name}: {exc}") from exc
