"""One road for every setting: layers applied as typed values, config.json rebuilding a run exactly,
--seed and train.seed as one setting, environment settings typed by the task's config class, and one
error line (exit 2) for an unknown key or a wrong type in any layer."""

from __future__ import annotations

import dataclasses
import json

import pytest
from conftest import TINY, only_run_dir

from agents.ppo import PPOConfig
from hypo_bench import run as run_cli
from hypo_bench.config import TrainConfig, config_dict, from_dict
from hypo_bench.plan import make_plan, resume_plan
from hypo_bench.registry import DATA_DIR, HarnessError


def _error_line(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1, err
    assert err[0].startswith("hypo_bench.run: error: ")
    return err[0]


# Every loop setting away from its default (env_config: a data-changing football setting).
CHANGED_LOOP = {
    "total_steps": 128, "num_envs": 2, "seed": 5, "reward": "dense", "eval_every": 64, "eval_episodes": 2,
    "eval_every_early": 32, "eval_early_until": 64, "snapshot_policies": True, "torch_threads": 2,
    "progress": False, "tensorboard": False, "render_final": True, "recipe": "learner", "vector_env": "sync",
    "env_threads": 2,
}


def test_resume_restores_every_loop_setting(tmp_path):
    defaults = TrainConfig()
    assert set(CHANGED_LOOP) | {"env_config"} == {f.name for f in dataclasses.fields(TrainConfig)}, \
        "a new loop setting: add it to CHANGED_LOOP"
    for key, value in CHANGED_LOOP.items():
        assert getattr(defaults, key) != value, key
    args = ["--domain", "football", "--algo", "ppo", "--set", "rollout_steps=32", "--set", "minibatch_size=32",
            "--set", "update_epochs=1", "--set", "env.line_defenders=3", "--out", str(tmp_path)]
    for key, value in CHANGED_LOOP.items():
        args += ["--set", f"train.{key}={value}"]
    assert run_cli.main(args) == 0
    run_dir = only_run_dir(tmp_path)
    assert run_dir.name.startswith("football-breakthrough-ppo-s5-")
    plan, _ = resume_plan(run_dir)
    for key, value in CHANGED_LOOP.items():
        assert getattr(plan.train, key) == value, key
    assert plan.train.env_config == {"line_defenders": 3}
    assert plan.ctx.algo_config.rollout_steps == 32 and plan.ctx.algo_config.update_epochs == 1
    # ... and the resumed run trains on with them (only the budget is extended).
    assert run_cli.main(["--resume", str(run_dir), "--steps", "192"]) == 0
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["seed"] == 5 and summary["reward"] == "dense" and summary["total_steps"] == 192
    assert len(list((run_dir / "checkpoints").glob("step_*.pt"))) >= 4  # snapshot_policies kept
    assert not list(run_dir.glob("events.out.tfevents.*"))  # tensorboard stayed off


def test_saved_configs_rebuild_exactly():
    plan = make_plan("mujoco", "hopper", "ppo", settings={"hidden": "32,16", "train.eval_early_until": 1000,
                                                         "env.level_size": "3"})
    as_json = json.loads(json.dumps(config_dict(plan.ctx.algo_config)))
    assert from_dict(PPOConfig, as_json, "saved") == plan.ctx.algo_config
    assert plan.ctx.algo_config.hidden == (32, 16)
    train_json = json.loads(json.dumps(config_dict(plan.train)))
    assert from_dict(TrainConfig, train_json, "saved") == plan.train
    assert plan.train.env_config == {"level_size": 3.0}


def test_seed_flag_and_train_seed_are_one_setting(tmp_path, capsys):
    assert run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--steps", "128", *TINY, "--set", "train.seed=3",
                         "--out", str(tmp_path)]) == 0
    run_dir = only_run_dir(tmp_path)
    assert run_dir.name.startswith("mujoco-hopper-ppo-s3-")
    assert json.loads((run_dir / "summary.json").read_text())["seed"] == 3
    assert json.loads((run_dir / "config.json").read_text())["train"]["seed"] == 3
    capsys.readouterr()
    assert run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--seed", "1", "--set", "train.seed=2",
                         "--out", str(tmp_path / "x")]) == 2
    assert "one setting" in _error_line(capsys)


@pytest.mark.parametrize("setting, names", [
    ("no_such_field=1", ["'no_such_field'", "learning_rate"]),
    ("train.no_such_field=1", ["'no_such_field'", "eval_episodes"]),
    ("env.no_such_field=1", ["'no_such_field'", "sparse_mode", "level_size"]),
    ("learning_rate=fast", ["'learning_rate'", "float"]),
    ("train.eval_episodes=2.5", ["'eval_episodes'", "int"]),
    ("env.level_size=wide", ["'level_size'", "float"]),
    ("env.full_info=maybe", ["'full_info'", "bool"]),
    ("train.recipe=fast", ["'fast'", "learner", "expert"]),
])
def test_unknown_or_mistyped_settings_in_every_layer(tmp_path, capsys, setting, names):
    code = run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--set", setting, "--out", str(tmp_path)])
    assert code == 2
    line = _error_line(capsys)
    for name in names:
        assert name in line, (name, line)
    assert not any(tmp_path.iterdir())  # nothing written


def test_a_sparse_reward_setting_keeps_the_shipped_data(capsys):
    plan = make_plan("mujoco", "hopper", "hypo", settings={"env.sparse_mode": "indicator", "kl_min": "0.05"})
    assert plan.demos_path == str(DATA_DIR / "mujoco" / "hopper" / "demos") and plan.demos_shipped
    assert plan.ctx.references is not None and plan.ctx.references.expert > 3000
    assert plan.train.env_config == {"sparse_mode": "indicator"}
    # A setting that changes the dense return asks for its own data.
    with pytest.raises(HarnessError, match="no demos are shipped for mujoco/hopper \\(max_episode_steps=500\\)"):
        make_plan("mujoco", "hopper", "hypo", settings={"env.max_episode_steps": 500})



def test_a_long_environment_config_names_a_folder_a_file_system_takes():
    # 30 football knobs named in full are about 800 characters (the file system's limit is 255 a name)
    from hypo_bench.registry import VARIANT_NAME_MAX, variant_name

    many = {f"knob_{i:02d}": 0.123456 * i for i in range(30)}
    name = variant_name(many)
    assert len(name.encode()) <= VARIANT_NAME_MAX and name.startswith("knob_00=0.0,knob_01=0.123456")
    assert name == variant_name(dict(reversed(list(many.items()))))  # the same config, the same folder
    assert name != variant_name({**many, "knob_29": 0.0})  # a change past the named part, another folder
    assert variant_name({"backend": "kinematic"}) == "backend=kinematic"  # short names stay as they were
    from domains.football.config import RANDOMIZED, FootballConfig

    knobs = {f"env.{k}": round(getattr(FootballConfig(), k) * 0.9, 4) for k in RANDOMIZED}  # a 400-character name
    plan = make_plan("football", "3v1", "hypo", settings=knobs, demos=str(DATA_DIR / "football" / "3v1" / "demos"))
    assert plan.train.env_config["tackle_prob"] == knobs["env.tackle_prob"]  # (references looked up by that name)


@pytest.mark.parametrize("domain,task,setting,other", [
    ("football", "3v1", "env.backend=standin", "env.max_steps=200"),
    ("uav", "corridor", "env.backend=jsbsim", "env.max_steps=50"),
    ("football", "3v1", "env.keeper_save_prob=1.0", "env.keeper_save_prob=0.5"),  # the task's own kwarg
])
def test_a_setting_given_its_default_value_keeps_the_shipped_data(domain, task, setting, other):
    key, value = setting.split("=")
    plan = make_plan(domain, task, "hypo", settings={key: value})
    assert plan.demos_path == str(DATA_DIR / domain / task / "demos") and plan.demos_shipped
    key, value = other.split("=")
    with pytest.raises(HarnessError, match=f"no demos are shipped for {domain}/{task}"):
        make_plan(domain, task, "hypo", settings={key: value})

def test_show_config_lists_environment_settings_with_their_docs(capsys):
    assert run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--set", "env.level_size=3", "--show-config"]) == 0
    out = capsys.readouterr().out
    assert "environment settings of mujoco/hopper (--set env.KEY=VALUE):" in out
    line = next(line for line in out.splitlines() if line.strip().startswith("level_size"))
    assert "3.0" in line and "Metres of forward progress per level" in line


def test_the_budget_rounding_is_recorded_and_said(tmp_path, capsys):
    assert run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--steps", "200", *TINY, "--out", str(tmp_path)]) == 0
    summary = json.loads((only_run_dir(tmp_path) / "summary.json").read_text())
    assert summary["budget"] == 200 and summary["total_steps"] == 256 and summary["rollout_size"] == 128
    assert "256 steps (the budget 200 rounded up to whole rollouts of 128)" in capsys.readouterr().out


def test_a_run_without_references_does_not_print_them(tmp_path, capsys):
    # max_episode_steps changes the dense return: no shipped references fit, and the line says so.
    assert run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--steps", "128", *TINY,
                         "--set", "env.max_episode_steps=50", "--out", str(tmp_path)]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    assert "normalized score n/a" in line and "no references" in line and "expert 100.0" not in line


def test_a_task_budget_applies_to_that_task_only_and_not_to_per_algorithm_budgets():
    from domains.base import Domain, DomainError, Preset
    from domains.mujoco import DOMAIN
    from hypo_bench import presets

    def budget(algo: str, task: str, expert: bool = False) -> int | None:
        return presets.budget(DOMAIN, task, algo, learner_core=not expert, expert=expert)

    assert budget("hypo", "walker2d") == budget("ppo", "walker2d") == 3_000_000
    assert budget("hypo", "hopper") == 2_000_000
    assert budget("bc", "walker2d") == 50_000  # BC's budget is gradient steps, its own
    assert budget("ppo", "walker2d", expert=True) == 1_000_000  # the dense expert's
    # An expert's per-task budget applies to the dense reward on that task only.
    assert budget("ppo", "halfcheetah", expert=True) == 5_000_000
    assert budget("ppo", "halfcheetah") == 2_000_000
    with pytest.raises(DomainError, match="unknown task"):
        Domain(name="x", tasks=DOMAIN.tasks, default_task="hopper",
               presets=(Preset("train.total_steps", 1, "a typo", task="hoper"),))
    with pytest.raises(DomainError, match="give a reason"):
        Preset("train.total_steps", 1, " ")
    # make_plan reads the task's budget, and the experts' budget with the dense reward.
    for task, steps in (("walker2d", 3_000_000), ("hopper", 2_000_000)):
        assert make_plan("mujoco", task, "ppo").train.total_steps == steps
    assert make_plan("mujoco", "halfcheetah", "ppo", settings={"train.reward": "dense"}).train.total_steps == 5_000_000
    assert make_plan("mujoco", "halfcheetah", "ppo", settings={
        "train.reward": "dense", "train.recipe": "learner"}).train.total_steps == 2_000_000


def test_a_third_party_domain_ships_its_own_presets_after_the_table():
    import domains.mujoco
    from domains.base import Preset
    from hypo_bench import presets

    mine = dataclasses.replace(domains.mujoco.DOMAIN, name="mine", presets=(
        Preset("train.total_steps", 12_345, "my budget"), Preset("ent_coef", 0.5, "my bonus", algo="ppo"),
        Preset("gamma", 0.9, "my core discount", when="learner")))
    chosen = presets.matching(mine, "hopper", "ppo", learner_core=True, expert=False)
    assert presets.layer(chosen, "train.")["total_steps"].value == 12_345
    algo = presets.layer(chosen, None, ["ent_coef", "gamma", "rollout_steps"])
    assert algo["ent_coef"].value == 0.5 and algo["gamma"].value == 0.9  # after the shared core's
    assert algo["rollout_steps"].value == 512  # the shared core still applies
    assert "nnpu" not in presets.layer(presets.matching(mine, "hopper", "hypo", learner_core=True, expert=False),
                                       None, ["nnpu"])  # MuJoCo's own entries belong to the name mujoco


def test_an_expert_seed_preset_names_known_tasks_and_defaults_to_0():
    from domains.mujoco import DOMAIN
    from hypo_bench import presets

    assert presets.value(DOMAIN, "halfcheetah", "demos.expert_seed", 0) == 1
    assert presets.value(DOMAIN, "ant", "demos.expert_seed", 0) == 0


def test_every_preset_names_a_real_setting_and_a_known_task():
    from hypo_bench import presets, registry

    algorithms = registry.registry().algorithms
    train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
    for name, entries in presets.TABLE.items():
        domain = registry.registry().domains.get(name)
        for preset in entries:
            assert name == presets.ALL or domain is not None, name
            if preset.task is not None:
                assert preset.task in domain.tasks, preset
            if preset.key.startswith("train."):
                assert preset.key[len("train."):] in train_fields, preset
            elif preset.key.startswith("demos."):
                assert preset.key == "demos.expert_seed", preset
            elif preset.algo is not None:
                assert preset.key in {f.name for f in dataclasses.fields(algorithms[preset.algo].config_class)}, preset
            else:
                assert any(preset.key in {f.name for f in dataclasses.fields(cls.config_class)}
                           for cls in algorithms.values()), preset
