"""What happens around the training loop: evaluation, metric logging, checkpoints, the progress bar.

The loop (:class:`hypo_bench.training.Trainer`) only collects and updates; at named points it calls
each callback in order (as SB3's ``common/callbacks.py``):

* ``on_training_start()``: the envs are reset (or restored on a resume), nothing trained yet;
* ``on_rollout_start()``: before each rollout is collected (offline algorithms: before each update);
* ``on_update_end(metrics)``: after each update; return ``False`` to stop training early;
* ``on_evaluation(row)``: an evaluation row was recorded (every callback sees every row);
* ``on_training_end()``: the budget is reached (or a callback stopped it); not called on an interrupt;
* ``close()``: always, last.

A callback reads the trainer it is attached to (``self.trainer``: ``global_step``, ``rows``, ``algo``,
``ctx``, ``config``, ``resumed``, ``sps``). Add your own from Python::

    class StopAt(Callback):
        def on_evaluation(self, row):
            self.target_reached = row["eval/normalized_score"] >= 90
        def on_update_end(self, metrics):
            return not getattr(self, "target_reached", False)

    execute(plan, callbacks=[StopAt()])
"""

from __future__ import annotations

import math
import sys
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from hypo_bench.curve import save_frames
from hypo_bench.evaluation import EvalResult, normalized, run_episodes
from hypo_bench.multiagent import make_task_env
from hypo_bench.rundir import BASE_COLUMNS, RunFolder

if TYPE_CHECKING:
    from hypo_bench.training import Trainer


class Callback:
    """Does nothing at every point; override what you need."""

    trainer: Trainer

    def init(self, trainer: Trainer) -> None:
        self.trainer = trainer

    def on_training_start(self) -> None:
        pass

    def on_rollout_start(self) -> None:
        pass

    def on_update_end(self, metrics: dict[str, float]) -> bool | None:
        return None

    def on_evaluation(self, row: dict[str, Any]) -> None:
        pass

    def on_training_end(self) -> None:
        pass

    def close(self) -> None:
        pass


class EvalCallback(Callback):
    """Deterministic dense-reward episodes of the current policy (observation statistics frozen), on the
    same start states at every evaluation: at the start, every ``every`` steps (``every_early`` before
    ``early_until``), and at the end of the budget. Each makes one row for the other callbacks."""

    def __init__(self, episodes: int, every: int = 0, every_early: int = 0, early_until: int = 0,
                 render_to: RunFolder | None = None):
        self.episodes, self.every, self.every_early, self.early_until = episodes, every, every_early, early_until
        self.render_to = render_to
        """Render one episode of the final policy into this folder (``final_episode.gif``)."""
        self.envs: list[gym.Env] | gym.vector.VectorEnv | None = None

    def init(self, trainer: Trainer) -> None:
        super().init(trainer)
        # 0: a fiftieth of the budget, at least one update's worth of steps.
        self.every = self.every or max(trainer.update_size, trainer.config.total_steps // 50)

    def on_training_start(self) -> None:
        self.pending_first = not self.trainer.resumed  # the untrained policy, once every callback has started
        self.next_eval = self._next_eval()

    def on_rollout_start(self) -> None:
        if self.pending_first:
            self.pending_first = False
            self.trainer.record_evaluation(self.row(self.evaluate()))

    def on_update_end(self, metrics: dict[str, float]) -> None:
        step, budget = self.trainer.global_step, self.trainer.config.total_steps
        if step >= self.next_eval or step >= budget:
            self.trainer.record_evaluation(self.row(self.evaluate()))
            self.next_eval = self._next_eval()

    def on_training_end(self) -> None:
        if self.render_to is not None:
            self._render_final()

    def close(self) -> None:
        if isinstance(self.envs, gym.vector.VectorEnv):
            self.envs.close()
            return
        for env in self.envs or []:
            env.close()

    def _next_eval(self) -> int:
        every = self.every
        if self.every_early and self.trainer.global_step < self.early_until:
            every = self.every_early
        return (self.trainer.global_step // every + 1) * every

    def _make_envs(self) -> list[gym.Env] | gym.vector.VectorEnv:
        if self.envs is None:  # made at the first evaluation, as the loop's envs are made first
            ctx, config = self.trainer.ctx, self.trainer.config
            task, env_config = ctx.task, config.env_config
            if (self.render_to is None and task.vector_entry_point is not None and not task.multi_agent
                    and config.vector_env == "native"):
                self.envs = task.make_vector(self.episodes, reward="dense", threads=config.env_threads, **env_config)
            else:
                render = {"render_mode": "rgb_array"} if self.render_to is not None else {}
                self.envs = [make_task_env(task, reward="dense", **env_config, **(render if i == 0 else {}))
                             for i in range(self.episodes)]
        return self.envs

    def evaluate(self, render: bool = False) -> EvalResult:
        algo = self.trainer.algo

        def policy(obs: np.ndarray) -> np.ndarray:
            return algo.act(obs, deterministic=True).actions

        return run_episodes(self._make_envs(), policy, self.trainer.seeds.evaluation, render_first=render)

    def row(self, result: EvalResult) -> dict[str, Any]:
        t = self.trainer
        returns, lengths = t.episode_returns, t.episode_lengths
        row: dict[str, Any] = {
            "step": t.global_step,
            "wall_time_s": round(t.wall_time(), 3),
            "eval/sparse_return": result.sparse_return,
            "eval/dense_return": result.dense_return,
            "eval/normalized_score": normalized(t.ctx.references, result.dense_return),
            "eval/success_rate": result.success_rate,
            "eval/episode_length": result.length,
            "charts/SPS": t.sps,
            "charts/episodic_return": float(np.mean(returns)) if returns else math.nan,
            "charts/episodic_length": float(np.mean(lengths)) if lengths else math.nan,
        }
        for key in t.columns:
            row.setdefault(key, t.latest_metrics.get(key, math.nan))
        return row

    def _render_final(self) -> None:
        try:
            result = self.evaluate(render=True)
        except Exception as exc:  # rendering is a nicety; never lose a finished run over it
            print(f"note: could not render the final policy: {exc}", file=sys.stderr)
            return
        frames = [f for f in result.frames if f is not None]
        if frames:
            self.render_to.write_file("final_episode.gif", save_frames(frames))


class CSVLogger(Callback):
    """One metrics.csv row per evaluation."""

    def __init__(self, folder: RunFolder):
        self.folder = folder

    def on_training_start(self) -> None:
        if not self.trainer.resumed:  # a resume has cut metrics.csv back to the checkpoint's rows
            self.folder.start_metrics(self.trainer.columns)

    def on_evaluation(self, row: dict[str, Any]) -> None:
        self.folder.append_metrics(self.trainer.columns, row)


class TensorBoardLogger(Callback):
    """TensorBoard events in the run folder: every update's metrics, every evaluation's scores."""

    def __init__(self, folder: RunFolder):
        self.folder, self.writer = folder, None

    def on_training_start(self) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(self.folder.path))
        if not self.trainer.resumed:
            self.writer.add_text("config", "```json\n" + (self.folder.path / "config.json").read_text() + "\n```")

    def on_update_end(self, metrics: dict[str, float]) -> None:
        step = self.trainer.global_step
        for key, value in metrics.items():
            self.writer.add_scalar(key, value, step)
        self.writer.add_scalar("charts/SPS", self.trainer.sps, step)
        if self.trainer.episode_returns:
            self.writer.add_scalar("charts/episodic_return", self.trainer.episode_returns[-1], step)

    def on_evaluation(self, row: dict[str, Any]) -> None:
        if self.writer is not None:
            for key in BASE_COLUMNS[2:7]:
                self.writer.add_scalar(key, row[key], row["step"])

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None


class CheckpointCallback(Callback):
    """checkpoints/last.pt after every evaluation (what a resume restarts from, with the rows written so
    far) and at the end; with ``snapshots``, also checkpoints/step_<N>.pt per evaluation."""

    def __init__(self, folder: RunFolder, snapshots: bool = False):
        self.folder, self.snapshots, self.saved_at = folder, snapshots, None

    def on_evaluation(self, row: dict[str, Any]) -> None:
        self.save()

    def on_training_end(self) -> None:
        if self.saved_at != self.trainer.global_step:
            self.save()

    def save(self) -> None:
        step = self.trainer.global_step
        self.folder.save_checkpoint(self.trainer.state_dict(), snapshot_step=step if self.snapshots else None)
        self.saved_at = step


class ProgressBar(Callback):
    """A tqdm bar on stderr with steps/s and the latest normalized score."""

    def on_training_start(self) -> None:
        from tqdm import tqdm

        t = self.trainer
        self.bar = tqdm(total=t.config.total_steps, initial=min(t.global_step, t.config.total_steps), unit="step",
                        unit_scale=True, desc=f"{t.ctx.domain.name}/{t.ctx.task.name} {t.ctx.algo_name}",
                        file=sys.stderr, dynamic_ncols=True)

    def on_update_end(self, metrics: dict[str, float]) -> None:
        self.bar.update(min(self.trainer.global_step, self.trainer.config.total_steps) - self.bar.n)

    def on_evaluation(self, row: dict[str, Any]) -> None:
        score = row["eval/normalized_score"]
        self.bar.set_postfix(sps=f"{self.trainer.sps:,.0f}", ret=f"{row['eval/dense_return']:.1f}",
                             score="n/a" if not math.isfinite(score) else f"{score:.1f}")

    def close(self) -> None:
        if getattr(self, "bar", None) is not None:
            self.bar.close()
