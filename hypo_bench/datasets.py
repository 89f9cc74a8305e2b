"""Demonstration datasets (Minari): writing them, reading them, and the demos a run learns from.

Learners get observations and actions only: :func:`load_demos` returns no rewards (the mean dense
return of the episodes is computed here, for the run record, not by a learner).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.rollout import Demonstrations
from domains.base import Domain, ReferenceScores, Task
from hypo_bench import registry as reg
from hypo_bench.multiagent import make_task_env
from hypo_bench.registry import HarnessError

DATASET_NAMESPACE = "hypo_bench"


# ------------------------------------------------------------------------------------------
# Minari datasets
def compress_hdf5(path: Path) -> None:
    """Rewrite a Minari HDF5 file with gzip-compressed datasets (h5py and Minari read them as they are; the
    values, groups and attributes stay the same). Minari writes uncompressed, and the demos ship in the wheel."""
    import h5py

    packed = path.with_name(path.name + ".gz.tmp")
    with h5py.File(path, "r") as source, h5py.File(packed, "w") as target:
        target.attrs.update(dict(source.attrs))

        def copy(name: str, item: Any) -> None:
            if isinstance(item, h5py.Group):
                target.require_group(name).attrs.update(dict(item.attrs))
                return
            # One chunk per array: an episode is small, and a row split across chunks (h5py's automatic
            # chunking) hides the repeats in a multi-agent row (each agent's observation beside the state) from gzip.
            compress = {"compression": "gzip", "compression_opts": 9, "chunks": item.shape} if item.size > 64 else {}
            target.create_dataset(name, data=item[()], **compress).attrs.update(dict(item.attrs))

        source.visititems(copy)
    os.replace(packed, path)


def write_dataset(
    dest: Path, dataset_name: str, episodes: list[dict[str, np.ndarray]], env: gym.Env,
    refs: ReferenceScores, extra_metadata: dict[str, Any],
) -> Path:
    """Write a Minari dataset (id ``hypo_bench/<dataset_name>``) into the folder ``dest``,
    replacing what was there only once the new one is complete."""
    import minari
    from minari.data_collector import EpisodeBuffer

    observation_space = _storage_space(env.observation_space)
    obs_dtype = getattr(observation_space, "dtype", None)
    buffers = [
        EpisodeBuffer(
            id=i,
            observations=list(np.asarray(ep["observations"], dtype=obs_dtype)),
            actions=list(ep["actions"]),
            rewards=list(ep["rewards"]),
            terminations=list(ep["terminations"]),
            truncations=list(ep["truncations"]),
            # a multi-agent episode's could_act flags, one row per action
            infos={"could_act": list(ep["could_act"])} if "could_act" in ep else {},
        )
        for i, ep in enumerate(episodes)
    ]
    final = Path(dest).resolve()  # Minari joins a relative MINARI_DATASETS_PATH onto itself
    final.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=final.parent) as tmp:
        previous = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = tmp
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # Minari's nudges about authors and links
                dataset = minari.create_dataset_from_buffers(
                    dataset_id=f"{DATASET_NAMESPACE}/{dataset_name}",
                    buffer=buffers,
                    env=env,
                    observation_space=observation_space,
                    algorithm_name="hypo_bench.demos (partial PPO expert)",
                    ref_min_score=refs.random,
                    ref_max_score=refs.expert,
                    description="Imperfect state-action demonstrations from a partly trained PPO checkpoint.",
                )
            # Minari keeps the reference scores only for an env with a Gymnasium spec (a multi-agent task's joint
            # env has none); they are the normalization of every run that learns from these demos.
            dataset.storage.update_metadata({"hypo_bench": extra_metadata, "ref_min_score": refs.random,
                                             "ref_max_score": refs.expert})
        finally:
            if previous is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = previous
        built = Path(tmp) / DATASET_NAMESPACE / dataset_name
        compress_hdf5(built / "data" / "main_data.hdf5")
        staging = final.with_name(final.name + ".new")
        shutil.rmtree(staging, ignore_errors=True)
        shutil.move(str(built), staging)
        if final.exists():
            shutil.rmtree(final)
        os.replace(staging, final)
    return final


def _storage_space(space: gym.Space) -> gym.Space:
    """The observation space a dataset is stored with: a float64 box becomes float32 (same shape
    and bounds). Learners read observations as float32 (:func:`load_demos`), so float64 storage
    only doubled the shipped files (MuJoCo's 1,000-step episodes) without changing a number."""
    if isinstance(space, gym.spaces.Box) and space.dtype == np.float64:
        return gym.spaces.Box(space.low.astype(np.float32), space.high.astype(np.float32), dtype=np.float32)
    return space


def _dataset_data_dir(path: Path) -> Path:
    for candidate in (path, path / "data"):
        if (candidate / "main_data.hdf5").is_file() and (candidate / "metadata.json").is_file():
            return candidate
    raise HarnessError(f"{path} is not a Minari dataset (data/main_data.hdf5 and metadata.json expected)")


def read_dataset(path: Path):
    """Open a Minari dataset folder (or its ``data/`` folder)."""
    from minari.dataset.minari_dataset import MinariDataset

    data_dir = _dataset_data_dir(path)
    try:
        return MinariDataset(data_dir)
    except Exception as exc:
        raise HarnessError(f"corrupt demo dataset {path}: {type(exc).__name__}: {exc}") from exc


def dataset_metadata(path: Path) -> dict[str, Any]:
    return json.loads((_dataset_data_dir(path) / "metadata.json").read_text())


def _shown(space: gym.Space) -> str:
    """A space on one short line (a Box's repr prints its bounds, which can run to pages)."""
    if isinstance(space, gym.spaces.Box):
        return f"Box(shape {space.shape}, {space.dtype})"
    return " ".join(str(space).split())


def _spaces_match(a: gym.Space, b: gym.Space) -> bool:
    if isinstance(a, gym.spaces.Discrete) and isinstance(b, gym.spaces.Discrete):
        return a.n == b.n
    if isinstance(a, gym.spaces.MultiDiscrete) and isinstance(b, gym.spaces.MultiDiscrete):
        return a.nvec.tolist() == b.nvec.tolist()
    if isinstance(a, gym.spaces.Box) and isinstance(b, gym.spaces.Box):
        return a.shape == b.shape
    return False


def load_demos(
    path: Path, observation_space: gym.Space, action_space: gym.Space, episodes: int | None = None
) -> tuple[Demonstrations, dict[str, Any]]:
    """Observations and actions of the first ``episodes`` episodes (no rewards), plus facts for
    the run record (including the demos' mean dense return, computed here, not by a learner)."""
    dataset = read_dataset(path)
    total = dataset.total_episodes
    if total == 0:
        raise HarnessError(f"demo dataset {path} is empty")
    if not _spaces_match(dataset.observation_space, observation_space):
        raise HarnessError(f"demo dataset {path} has observation space {_shown(dataset.observation_space)}, the task "
                           f"{_shown(observation_space)}")
    if not _spaces_match(dataset.action_space, action_space):
        raise HarnessError(f"demo dataset {path} has action space {_shown(dataset.action_space)}, the task "
                           f"{_shown(action_space)}")
    if episodes is not None and not 1 <= episodes <= total:
        raise HarnessError(f"--demo-episodes {episodes} is outside 1..{total} (episodes in {path})")
    n = total if episodes is None else episodes
    multi_agent = isinstance(action_space, gym.spaces.MultiDiscrete)
    obs, acts, starts, returns, could_act = [], [], [], [], []
    try:
        for ep in dataset.iterate_episodes(list(range(n))):
            o = np.asarray(ep.observations, dtype=np.float32)[:-1]  # Minari keeps T+1 observations
            a = np.asarray(ep.actions)
            if len(o) != len(a) or len(a) == 0:
                raise HarnessError(f"demo dataset {path}: episode {ep.id} is malformed")
            if o.shape[1:] != observation_space.shape or a.shape[1:] != action_space.shape:
                raise HarnessError(f"demo dataset {path}: episode {ep.id} has observations of shape {o.shape[1:]} "
                                   f"and actions of shape {a.shape[1:]}, the task {observation_space.shape} and "
                                   f"{action_space.shape}")
            if multi_agent:
                flags = np.asarray((ep.infos or {}).get("could_act", ()))
                if flags.shape != a.shape or flags.dtype != np.bool_:
                    raise HarnessError(f"demo dataset {path}: episode {ep.id} has no could_act flag per agent and "
                                       "step (a multi-agent task's demos hold them)")
                could_act.append(flags)
            obs.append(o)
            acts.append(a.astype(np.float32 if isinstance(action_space, gym.spaces.Box) else np.int64))
            s = np.zeros(len(a), dtype=bool)
            s[0] = True
            starts.append(s)
            returns.append(float(np.sum(ep.rewards)))
    except HarnessError:
        raise
    except Exception as exc:
        raise HarnessError(f"corrupt demo dataset {path}: {type(exc).__name__}: {exc}") from exc
    observations, actions = np.concatenate(obs), np.concatenate(acts)
    if not (np.all(np.isfinite(observations)) and np.all(np.isfinite(actions))):
        raise HarnessError(f"demo dataset {path} contains NaN or infinite values")
    meta = dataset_metadata(path)
    extra = meta.get("hypo_bench") or {}
    if not isinstance(extra, dict):
        raise HarnessError(f"corrupt demo dataset {path}: its hypo_bench metadata is not a table")
    for key in ("ref_min_score", "ref_max_score"):
        value = meta.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int | float)
                                  or not math.isfinite(value)):
            raise HarnessError(f"corrupt demo dataset {path}: its {key} is not a finite number ({value!r})")
    info = {
        "path": str(path),
        "episodes_used": n,
        "episodes_available": total,
        "transitions": int(len(observations)),
        "dense_return": float(np.mean(returns)),
        "ref_min_score": meta.get("ref_min_score"),
        "ref_max_score": meta.get("ref_max_score"),
        "source": extra.get("source_checkpoint"),
        "versions": extra.get("versions"),
    }
    flags = np.concatenate(could_act) if multi_agent else None
    return Demonstrations(observations, actions, np.concatenate(starts), could_act=flags), info


def default_dataset_path(domain: str, task: Task, env_config: dict[str, Any] | None = None) -> Path:
    """The task's shipped demos (for the data variant of ``env_config``)."""
    return reg.task_data_dir(domain, task, env_config) / "demos"


def load_demos_for_run(
    domain: Domain, task: Task, path: str | None, episodes: int | None, env_config: dict[str, Any] | None = None
) -> tuple[Demonstrations, dict[str, Any], str]:
    """The demos a run learns from: ``path`` or the task's shipped set, validated."""
    dataset_path = Path(path) if path else default_dataset_path(domain.name, task, env_config)
    if not path and not dataset_path.exists():
        variant = reg.variant_name(task.data_variant(env_config))
        extra = "".join(f" --set env.{k}={v}" for k, v in sorted(task.data_variant(env_config).items()))
        raise HarnessError(
            f"no demos are shipped for {domain.name}/{task.name}{f' ({variant})' if variant else ''}; make them with "
            f"python -m hypo_bench.demos --domain {domain.name} --task {task.name}{extra}, or pass --demos PATH"
        )
    if not dataset_path.exists():
        raise HarnessError(f"demo dataset {dataset_path} does not exist")
    env = make_task_env(task, reward="sparse", **(env_config or {}))
    try:
        demos, info = load_demos(dataset_path, env.observation_space, env.action_space, episodes)
    finally:
        env.close()
    refs = reg.references(domain.name, task, env_config)
    info["normalized_score"] = refs.normalize(info["dense_return"]) if refs else None
    return demos, info, str(dataset_path)
