"""The run's pictures: its learning curve (curve.png) and an animation of its final policy."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def plot_curve(rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> bytes:
    """The learning curve as PNG bytes: the normalized score with the demo and expert lines, as in the
    paper's figures (the dense return when the task has no references)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in rows]
    scores = [r["eval/normalized_score"] for r in rows]
    use_norm = any(isinstance(s, float) and math.isfinite(s) for s in scores)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if use_norm:
        ax.plot(steps, scores, label=summary["algo"].upper(), color="tab:red")
        ax.axhline(100.0, color="black", linestyle="--", linewidth=1, label="Expert")
        demo = summary["references"].get("demo_normalized")
        if demo is not None:
            ax.axhline(demo, color="tab:gray", linestyle=":", linewidth=1.5, label="Demo")
        ax.set_ylabel("normalized score (random 0, expert 100)")
    else:
        ax.plot(steps, [r["eval/dense_return"] for r in rows], label=summary["algo"].upper(), color="tab:red")
        ax.set_ylabel("dense return")
    ax.set_xlabel("env steps")
    ax.set_title(f"{summary['domain']}/{summary['task']} ({summary['reward']} reward, seed {summary['seed']})")
    if rows:
        ax.legend(loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def save_frames(frames: Sequence[np.ndarray], fps: int = 10) -> bytes:
    """Rendered frames (every second one) as animated GIF bytes."""
    from PIL import Image

    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames[::2]]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], duration=1000 // fps, loop=0)
    return buffer.getvalue()
