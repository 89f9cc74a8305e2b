"""Pictures of the course and a flown path: top-down and side views, drawn with numpy.

* :func:`render_flight` returns an ``rgb_array`` frame (uint8, H x W x 3): the top-down view
  (forward +y to the right, +x, the drone's left, up) above the side view (altitude up).
  Obstacles are shaded by how much of the hidden axis they block (black: all of it; grey:
  part, e.g. the wall around a window's hole), gates are green lines, the path is red, the start
  blue, and the end marked green (course completed) or red (anything else).
* :func:`save_flight_picture` writes a PNG (matplotlib, Agg) of an env's last flight, or of
  ``{"course": Course, "path": [(x, y, h), ...]}``, with axes in metres; returns the path written.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from domains.uav.course import Course, Polytope

PX_PER_M = 10
_Y_MIN, _Y_PAD = -2.0, 3.0
_SLICES = 8
_cache: dict[int, tuple[Course, np.ndarray, np.ndarray]] = {}


def _occupancy(parts: list[Polytope], a_axis: int, b_axis: int, hidden_axis: int, a_vals: np.ndarray,
               b_vals: np.ndarray, hidden_vals: np.ndarray) -> np.ndarray:
    """Fraction of ``hidden_vals`` slices occupied, on the (a, b) grid."""
    grid = np.zeros((len(a_vals), len(b_vals), len(hidden_vals)), dtype=bool)
    shape = [1, 1, 1]
    coords = {}
    for axis, vals, pos in ((a_axis, a_vals, 0), (b_axis, b_vals, 1), (hidden_axis, hidden_vals, 2)):
        s = list(shape)
        s[pos] = len(vals)
        coords[axis] = vals.reshape(s)
    for p in parts:
        inside = np.ones_like(grid)
        for n, c, w in zip(p.normals, p.centers, p.halfwidths, strict=True):
            proj = n[0] * coords[0] + n[1] * coords[1] + n[2] * coords[2]
            inside &= np.abs(proj - c) <= w
        grid |= inside
    return grid.mean(axis=2)


def _backgrounds(course: Course) -> tuple[np.ndarray, np.ndarray]:
    got = _cache.get(id(course))
    if got is not None and got[0] is course:
        return got[1], got[2]
    y_max = course.gates[-1] + _Y_PAD
    ys = np.arange(_Y_MIN, y_max, 1.0 / PX_PER_M) + 0.5 / PX_PER_M
    xs = (np.arange(course.width / 2, -course.width / 2, -1.0 / PX_PER_M) - 0.5 / PX_PER_M)
    hs = (np.arange(course.height, 0.0, -1.0 / PX_PER_M) - 0.5 / PX_PER_M)
    h_slices = (np.arange(_SLICES) + 0.5) * course.height / _SLICES
    x_slices = (np.arange(_SLICES) + 0.5) * course.width / _SLICES - course.width / 2
    top = _occupancy(course.polytopes, 0, 1, 2, xs, ys, h_slices)
    side = _occupancy(course.polytopes, 2, 1, 0, hs, ys, x_slices)
    _cache.clear()
    _cache[id(course)] = (course, top, side)
    return top, side


def _shade(occ: np.ndarray) -> np.ndarray:
    img = np.full(occ.shape + (3,), 255, dtype=np.uint8)
    v = (255 - (occ * 215 + 40 * (occ > 0))).astype(np.uint8)
    img[...] = v[..., None]
    return img


def _to_px(course: Course, y: float, other: float, other_max: float) -> tuple[int, int]:
    col = int((y - _Y_MIN) * PX_PER_M)
    row = int((other_max - other) * PX_PER_M)
    return row, col


def _draw_path(img: np.ndarray, rows: np.ndarray, cols: np.ndarray, color) -> None:
    if len(rows) == 0:
        return
    if len(rows) > 1:  # densify so the polyline has no gaps
        seg = np.hypot(np.diff(rows), np.diff(cols))
        n = np.maximum(1, np.ceil(seg * 2).astype(int))
        r = np.concatenate([np.linspace(rows[i], rows[i + 1], n[i], endpoint=False) for i in range(len(n))]
                           + [rows[-1:]])
        c = np.concatenate([np.linspace(cols[i], cols[i + 1], n[i], endpoint=False) for i in range(len(n))]
                           + [cols[-1:]])
    else:
        r, c = rows, cols
    r = np.clip(np.round(r).astype(int), 0, img.shape[0] - 1)
    c = np.clip(np.round(c).astype(int), 0, img.shape[1] - 1)
    img[r, c] = color


def _mark(img: np.ndarray, row: int, col: int, color, size: int = 2) -> None:
    r0, r1 = max(row - size, 0), min(row + size + 1, img.shape[0])
    c0, c1 = max(col - size, 0), min(col + size + 1, img.shape[1])
    img[r0:r1, c0:c1] = color


def _panel(course: Course, occ: np.ndarray, path: np.ndarray, other_axis: int, other_max: float,
           success: bool) -> np.ndarray:
    img = _shade(occ)
    for g in course.gates:
        col = int((g - _Y_MIN) * PX_PER_M)
        if 0 <= col < img.shape[1]:
            img[::3, col] = (40, 170, 60)
    if len(path):
        rows = (other_max - path[:, other_axis]) * PX_PER_M
        cols = (path[:, 1] - _Y_MIN) * PX_PER_M
        _draw_path(img, rows, cols, (220, 30, 30))
        _mark(img, int(rows[0]), int(cols[0]), (40, 80, 220))
        _mark(img, int(np.clip(rows[-1], 0, img.shape[0] - 1)), int(np.clip(cols[-1], 0, img.shape[1] - 1)),
              (40, 170, 60) if success else (220, 30, 30))
    return img


def render_flight(course: Course, path, success: bool | None = None) -> np.ndarray:
    """The rgb_array frame: top-down view above side view, with ``path`` (positions x, y, h)."""
    top_occ, side_occ = _backgrounds(course)
    p = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    if success is None:
        success = bool(len(p)) and p[-1, 1] >= course.gates[-1]
    top = _panel(course, top_occ, p, 0, course.width / 2, success)
    side = _panel(course, side_occ, p, 2, course.height, success)
    gap = np.full((6, top.shape[1], 3), 255, dtype=np.uint8)
    frame = np.concatenate([top, gap, side], axis=0)
    border = np.zeros((frame.shape[0] + 2, frame.shape[1] + 2, 3), dtype=np.uint8)
    border[1:-1, 1:-1] = frame
    return border


def save_flight_picture(env_or_path_data: Any, path: str) -> str:
    """Save a PNG of a flight: an env (its course and ``flight_path``) or a dict with ``course``
    (a :class:`Course`) and ``path`` (positions). Returns ``path``."""
    data = env_or_path_data
    if isinstance(data, dict):
        course, flown = data["course"], data["path"]
        title = data.get("title", "")
    else:
        env = getattr(data, "unwrapped", data)
        course, flown = env.course, env.flight_path
        title = f"{env.config.task} ({env.config.backend}): {env._gates} gates, {env.end_reason or 'in flight'}"
    frame = render_flight(course, flown)
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    top_h = int(round(course.width * PX_PER_M))
    fig = Figure(figsize=(12, 4.2), dpi=100)
    y_max = _Y_MIN + (frame.shape[1] - 2) / PX_PER_M
    ax1 = fig.add_subplot(2, 1, 1)
    ax1.imshow(frame[1:1 + top_h, 1:-1], extent=(_Y_MIN, y_max, -course.width / 2, course.width / 2), aspect="equal")
    ax1.set_ylabel("x north (m)")
    ax1.set_title(title or "UAV corridor flight")
    ax2 = fig.add_subplot(2, 1, 2)
    ax2.imshow(frame[1 + top_h + 6:-1, 1:-1], extent=(_Y_MIN, y_max, 0, course.height), aspect="equal")
    ax2.set_ylabel("altitude (m)")
    ax2.set_xlabel("y east, forward (m)")
    fig.tight_layout()
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    tmp = path + ".tmp.png"
    fig.savefig(tmp)
    os.replace(tmp, path)
    return path
