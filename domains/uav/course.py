"""The obstacle course: analytic convex obstacles, gates, collision and ray casting.

Frame: positions are ``(x, y, h)`` in metres, ``x`` north (lateral; the drone faces east, so +x
is its left), ``y`` east (forward along the corridor, AirsimDRL's +y), ``h`` altitude above the
floor (up). MAVLink's LOCAL_NED is the same frame with ``z = -h``.

Every obstacle is made of convex polytopes written as intersections of slabs
``|n . p - c| <= w`` (a box is 3 slabs, an octagonal column or bar 5). That single form gives
exact ray casting (slab method) and a sphere-vs-obstacle collision test (each slab widened by the
sphere radius; exact on faces, slightly conservative at edges), both vectorized with numpy. The
corridor's floor, ceiling and side walls are boxes too, so one code path covers everything.

Shapes of the fixed ``corridor`` course (AirsimDRL's "original" order): a vertical column, a
horizontal bar across the corridor, a wall with a window, a curved wall (an arc of thin boxes);
gates at 7, 17, 27.5, 45 and 57 m forward.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

import numpy as np

GATES = (7.0, 17.0, 27.5, 45.0, 57.0)
"""AirsimDRL's checkpoint distances along +y (m); the last one is the goal."""

_BIG = 1e9


@dataclass(frozen=True)
class Polytope:
    """A convex solid ``{p : |normals[k] . p - centers[k]| <= halfwidths[k] for all k}``."""

    name: str
    """Which obstacle (or bound: ``floor``, ``ceiling``, ``wall_left``, ``wall_right``) it belongs to."""
    normals: tuple[tuple[float, float, float], ...]
    """Unit slab normals."""
    centers: tuple[float, ...]
    """Slab centre offsets along each normal."""
    halfwidths: tuple[float, ...]
    """Slab half widths."""
    y_range: tuple[float, float]
    """Extent along y (for culling)."""

    def contains(self, p, margin: float = 0.0) -> bool:
        """True if point ``p`` is inside the solid grown by ``margin`` (slab-wise)."""
        for n, c, w in zip(self.normals, self.centers, self.halfwidths, strict=True):
            if abs(n[0] * p[0] + n[1] * p[1] + n[2] * p[2] - c) > w + margin:
                return False
        return True


def box(name: str, center, half, yaw: float = 0.0) -> Polytope:
    """A box with half extents ``half`` (local x, y, h), rotated by ``yaw`` about the vertical."""
    cx, cy, ch = (float(v) for v in center)
    c, s = math.cos(yaw), math.sin(yaw)
    axes = ((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))
    centers = tuple(a[0] * cx + a[1] * cy + a[2] * ch for a in axes)
    ext_y = abs(s) * half[0] + abs(c) * half[1]
    return Polytope(name, axes, centers, tuple(float(v) for v in half), (cy - ext_y, cy + ext_y))


def prism(name: str, center, radius: float, axis: str, half_length: float = _BIG) -> Polytope:
    """A regular octagonal prism (circumscribing a circle of ``radius``) along ``axis`` ``x`` or ``h``."""
    cx, cy, ch = (float(v) for v in center)
    normals: list[tuple[float, float, float]] = []
    if axis == "h":  # vertical column: octagon in the x-y plane
        for k in range(4):
            a = k * math.pi / 4
            normals.append((math.cos(a), math.sin(a), 0.0))
        normals.append((0.0, 0.0, 1.0))
    elif axis == "x":  # horizontal bar across the corridor: octagon in the y-h plane
        for k in range(4):
            a = k * math.pi / 4
            normals.append((0.0, math.cos(a), math.sin(a)))
        normals.append((1.0, 0.0, 0.0))
    else:
        raise ValueError(f"prism axis must be 'x' or 'h', got {axis!r}")
    centers = tuple(n[0] * cx + n[1] * cy + n[2] * ch for n in normals)
    widths = tuple([float(radius)] * 4 + [float(half_length)])
    return Polytope(name, tuple(normals), centers, widths, (cy - radius, cy + radius))


@dataclass
class Obstacle:
    """One obstacle of the course: convex parts plus where a pilot would pass it."""

    kind: str
    """``column``, ``bar``, ``window`` or ``curved_wall``."""
    parts: list[Polytope]
    """Its convex pieces."""
    passage: tuple[float, float]
    """A free (x, h) to fly through when passing it (used by the scripted pilot)."""
    y_pass: float
    """The y at which ``passage`` applies (the obstacle's depth centre)."""

    @property
    def y_range(self) -> tuple[float, float]:
        return (min(p.y_range[0] for p in self.parts), max(p.y_range[1] for p in self.parts))


# ---------------------------------------------------------------- obstacle builders


def column(y: float, x: float, radius: float, height: float) -> Obstacle:
    """A vertical column from floor to ceiling at (x, y)."""
    part = prism("column", (x, y, height / 2), radius, "h", half_length=height / 2 + 1.0)
    side = 1.0 if x <= 0 else -1.0
    return Obstacle("column", [part], (x + side * (radius + 1.2), 1.5), y)


def bar(y: float, h: float, radius: float, width: float, height: float) -> Obstacle:
    """A horizontal bar across the whole corridor at altitude ``h``."""
    part = prism("bar", (0.0, y, h), radius, "x", half_length=width / 2 + 1.0)
    above = h + radius + 0.9
    below = h - radius - 0.6
    pass_h = above if above <= height - 0.8 or below < 0.6 else below
    return Obstacle("bar", [part], (0.0, pass_h), y)


def window(y: float, hole_x: float, hole_h: float, hole_w: float, hole_ht: float, width: float,
           height: float, thickness: float = 0.3) -> Obstacle:
    """A full wall across the corridor with a rectangular hole centred at (hole_x, hole_h)."""
    half_t = thickness / 2
    x0, x1 = hole_x - hole_w / 2, hole_x + hole_w / 2
    h0, h1 = hole_h - hole_ht / 2, hole_h + hole_ht / 2
    wl, wr = -width / 2 - 1.0, width / 2 + 1.0
    top, bottom = height + 1.0, -1.0
    parts = [
        box("window", ((wl + x0) / 2, y, height / 2), ((x0 - wl) / 2, half_t, height / 2 + 1.0)),
        box("window", ((x1 + wr) / 2, y, height / 2), ((wr - x1) / 2, half_t, height / 2 + 1.0)),
        box("window", (hole_x, y, (bottom + h0) / 2), (hole_w / 2, half_t, (h0 - bottom) / 2)),
        box("window", (hole_x, y, (h1 + top) / 2), (hole_w / 2, half_t, (top - h1) / 2)),
    ]
    return Obstacle("window", parts, (hole_x, hole_h), y)


def curved_wall(y: float, width: float, height: float, gap_side: float = -1.0, radius: float = 3.5,
                gap: float = 1.7, thickness: float = 0.2, segments: int = 7) -> Obstacle:
    """A vertical wall bent in an arc (a cup open toward the drone) leaving a ``gap`` at one side.

    ``gap_side`` -1 leaves the gap at -x (the drone's right), +1 at +x. The arc's front points sit
    at ``y`` and it bulges ``radius`` metres forward; it is built of ``segments`` thin boxes.
    """
    s = 1.0 if gap_side < 0 else -1.0  # the closed end touches the wall on side s
    wall_x = s * width / 2
    # circle centre so that the closed end (angle pi or 0) touches the wall on side s
    cx = wall_x - s * radius
    # the open end: x at which the arc ends, leaving the gap to the other wall
    x_end = -s * (width / 2 - gap - thickness / 2)
    cos_end = (x_end - cx) / radius
    cos_end = max(-1.0, min(1.0, cos_end))
    a_closed = 0.0 if s > 0 else math.pi
    a_open = math.acos(cos_end)
    # both ends within [0, pi], so the arc bulges forward (+y) like a cup facing the drone
    a0, a1 = (a_closed, a_open) if s > 0 else (a_open, a_closed)
    parts = []
    for k in range(segments):
        t0 = a0 + (a1 - a0) * k / segments
        t1 = a0 + (a1 - a0) * (k + 1) / segments
        p0 = (cx + radius * math.cos(t0), y + radius * math.sin(t0))
        p1 = (cx + radius * math.cos(t1), y + radius * math.sin(t1))
        mx, my = (p0[0] + p1[0]) / 2, (p0[1] + p1[1]) / 2
        seg = math.hypot(p1[0] - p0[0], p1[1] - p0[1])
        yaw = math.atan2(p1[1] - p0[1], p1[0] - p0[0])
        parts.append(box("curved_wall", (mx, my, height / 2),
                         (seg / 2 + thickness / 2, thickness / 2, height / 2 + 1.0), yaw=yaw))
    gap_center = x_end - s * (gap / 2 + thickness / 2)
    end_y = y + radius * math.sin(a_open)
    return Obstacle("curved_wall", parts, (gap_center, 1.5), end_y)


# ---------------------------------------------------------------- the course


@dataclass
class Course:
    """A corridor with obstacles and gates. Build with :func:`fixed_course` or :func:`random_course`."""

    width: float
    """Corridor width (m); the side walls sit at x = +-width/2."""
    height: float
    """Ceiling altitude (m); the floor is at h = 0."""
    obstacles: list[Obstacle]
    """Obstacles, in order along y."""
    gates: tuple[float, ...] = GATES
    """Gate distances along y (m); passing the last one completes the course."""
    start: tuple[float, float, float] = (0.0, 0.0, 1.5)
    """Start position (x, y, h)."""
    back_limit: float = -0.5
    """Flying back to y below this ends the episode (AirsimDRL: -0.5 m)."""
    polytopes: list[Polytope] = field(init=False)
    bounds: list[Polytope] = field(init=False)

    def __post_init__(self) -> None:
        w, h = self.width, self.height
        length = 200.0
        self.bounds = [
            box("floor", (0.0, 50.0, -5.0), (w / 2 + 10.0, length, 5.0)),
            box("ceiling", (0.0, 50.0, h + 5.0), (w / 2 + 10.0, length, 5.0)),
            box("wall_left", (w / 2 + 5.0, 50.0, h / 2), (5.0, length, h / 2 + 10.0)),
            box("wall_right", (-w / 2 - 5.0, 50.0, h / 2), (5.0, length, h / 2 + 10.0)),
        ]
        self.polytopes = [p for o in self.obstacles for p in o.parts]
        self._segments: tuple[list[float], list] = ([], [])
        self._seg_margin = -1.0

    # -------------------------------------------------------------- collision
    def _collision_segments(self, margin: float):
        """Breakpoints along y and, per interval, the polytopes whose y extent (grown by
        ``margin``) covers it, as plain tuples for a fast pure-Python slab test."""
        if self._seg_margin == margin:
            return self._segments
        edges = sorted({v for p in self.polytopes for v in (p.y_range[0] - margin, p.y_range[1] + margin)})
        groups: list = []
        cuts = [-_BIG, *edges, _BIG]
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            mid = hi - 1.0 if lo <= -_BIG else (lo + 1.0 if hi >= _BIG else (lo + hi) / 2)
            members = tuple(
                (p.name, tuple(zip(p.normals, p.centers, p.halfwidths, strict=True)))
                for p in self.polytopes
                if p.y_range[0] - margin <= mid <= p.y_range[1] + margin
            )
            groups.append(members or None)
        self._segments = (edges, groups)
        self._seg_margin = margin
        return self._segments

    def collision(self, points, radius: float) -> tuple[int, str] | None:
        """First sample (index, what was hit) at which a sphere of ``radius`` touches anything.

        ``points`` is a sequence of (x, y, h) positions along one step, in flight order. Returns
        None if every sample is free. Bounds are reported as ``floor``, ``ceiling``,
        ``wall_left`` (+x), ``wall_right`` (-x); obstacles by their kind.
        """
        half_w = self.width / 2 - radius
        top = self.height - radius
        edges, groups = self._collision_segments(radius)
        for i, (x, y, h) in enumerate(points):
            if h < radius:
                return (i, "floor")
            if h > top:
                return (i, "ceiling")
            if x > half_w:
                return (i, "wall_left")
            if x < -half_w:
                return (i, "wall_right")
            group = groups[bisect.bisect_right(edges, y)]
            if group is None:
                continue
            for name, slabs in group:
                for n, c, w in slabs:
                    if abs(n[0] * x + n[1] * y + n[2] * h - c) > w + radius:
                        break
                else:
                    return (i, name)
        return None

    def point_collides(self, p, radius: float = 0.0) -> str | None:
        """What a sphere of ``radius`` at ``p`` touches (``None`` if free)."""
        hit = self.collision([tuple(float(v) for v in p)], radius)
        return None if hit is None else hit[1]

    # -------------------------------------------------------------- sensing
    def ray_caster(self, directions: np.ndarray, max_range: float) -> RayCaster:
        """A ray caster for fixed world-frame unit ``directions`` (n, 3)."""
        w, h = self.width, self.height
        interior = box("interior", (0.0, 0.0, h / 2), (w / 2, _BIG, h / 2))
        return RayCaster(interior, self.polytopes, directions, max_range)

    def next_gate_index(self, y: float) -> int:
        """How many gates lie at or behind ``y``."""
        return bisect.bisect_right(self.gates, y)


class RayCaster:
    """Exact ray casting of fixed directions against convex polytopes (slab method).

    The corridor is one ``interior`` box whose exit distance (the far slab crossing) bounds every
    ray; obstacles use the near crossing. Because the directions are fixed, every slab crossing
    is an affine function of the origin, ``t = G - A @ origin``, precomputed here. Obstacles out
    of reach (behind a forward-only fan, or beyond ``max_range``) are culled per stretch of y,
    with the sliced arrays cached. A cast is one call of a numba kernel (``_raycast``);
    :meth:`cast_reference` is the same arithmetic in numpy.
    """

    def __init__(self, interior: Polytope, polytopes: list[Polytope], directions: np.ndarray,
                 max_range: float) -> None:
        d = np.asarray(directions, dtype=np.float64)
        self.n_rays = d.shape[0]
        self.max_range = float(max_range)
        self._parts = [interior, *polytopes]
        s_max = max(len(p.normals) for p in self._parts)
        self._s = s_max
        per_part = []
        for p in self._parts:
            normals = np.zeros((s_max, 3))
            centers = np.zeros(s_max)
            widths = np.zeros(s_max)
            for k in range(s_max):  # padding repeats the first slab (no effect on the result)
                j = k if k < len(p.normals) else 0
                normals[k], centers[k], widths[k] = p.normals[j], p.centers[j], p.halfwidths[j]
            dn = normals @ d.T  # (S, n)
            dn = np.where(np.abs(dn) < 1e-12, 1e-12, dn)
            inv = 1.0 / dn
            sign = np.sign(dn)
            near = (centers[:, None] - sign * widths[:, None]) * inv
            far = (centers[:, None] + sign * widths[:, None]) * inv
            g = np.stack([near, -far])  # (2, S, n)
            inv2 = np.stack([inv, -inv])
            a = inv2[..., None] * normals[None, :, None, :]  # (2, S, n, 3)
            per_part.append((g, a))
        self._g_all = np.stack([g for g, _ in per_part], axis=2)  # (2, S, P, n)
        self._a_all = np.stack([a for _, a in per_part], axis=2)  # (2, S, P, n, 3)
        forward_only = bool(np.min(d[:, 1]) > 0.0)
        reach_back = 0.0 if forward_only else self.max_range
        ranges = [p.y_range for p in polytopes]
        edges = sorted({v for lo, hi in ranges for v in (lo - self.max_range, hi + reach_back)})
        self._edges = edges
        cuts = [-_BIG, *edges, _BIG]
        self._keys = []
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            mid = hi - 1.0 if lo <= -_BIG else (lo + 1.0 if hi >= _BIG else (lo + hi) / 2)
            self._keys.append((0, *(j + 1 for j, (a, b) in enumerate(ranges)
                                     if a - self.max_range <= mid <= b + reach_back)))
        self._cache: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray, tuple[int, int, int, int]]] = {}
        from domains.uav._raycast import cast_into  # numba: imported when a fan is first built

        self._kernel = cast_into

    def _arrays(self, key: tuple[int, ...]):
        got = self._cache.get(key)
        if got is None:
            idx = list(key)
            g = np.ascontiguousarray(self._g_all[:, :, idx]).reshape(-1)
            a = np.ascontiguousarray(self._a_all[:, :, idx]).reshape(-1, 3)
            got = (g, a, (2, self._s, len(idx), self.n_rays))
            self._cache[key] = got
        return got

    def cast(self, origin) -> np.ndarray:
        """Range along each direction from ``origin`` (x, y, h) to the first surface (<= max_range)."""
        out = np.empty(self.n_rays)
        self.cast_into(origin, out)
        return out

    def cast_into(self, origin, out: np.ndarray, low: float = -math.inf, scale: float = 1.0) -> None:
        """``out[:n_rays] = max(range, low) * scale`` (the observation's clipped, scaled fan), in
        one compiled call."""
        x, y, h = float(origin[0]), float(origin[1]), float(origin[2])
        g, a, shape = self._arrays(self._keys[bisect.bisect_right(self._edges, y)])
        self._kernel(g, a, shape[1], shape[2], shape[3], x, y, h, self.max_range, low, scale, out)

    def cast_reference(self, origin) -> np.ndarray:
        """:meth:`cast` in numpy (the same arithmetic; what the compiled kernel is tested against)."""
        origin = np.asarray(origin, dtype=np.float64)
        g, a, shape = self._arrays(self._keys[bisect.bisect_right(self._edges, float(origin[1]))])
        x = g - a @ origin
        x.shape = shape
        m = _max_reduce(x, axis=1)  # (2, P, n): t_near, -t_far per part and ray
        t = _maximum(m[0], 0.0)
        t[t + m[1] > 0.0] = self.max_range  # missed (entry after exit, or exit behind)
        t[0] = -m[1, 0]  # the interior counts by its exit
        out = _min_reduce(t, axis=0)
        _minimum(out, self.max_range, out=out)
        return out


_max_reduce = np.maximum.reduce
_min_reduce = np.minimum.reduce
_maximum = np.maximum
_minimum = np.minimum


def ray_directions(azimuths_deg, elevations_deg) -> np.ndarray:
    """Unit directions (n, 3) for every (elevation, azimuth) pair; azimuth 0 is forward (+y),
    positive toward +x (the drone's left); elevation positive upward."""
    out = []
    for el in elevations_deg:
        for az in azimuths_deg:
            a, e = math.radians(az), math.radians(el)
            out.append((math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)))
    return np.asarray(out, dtype=np.float64)


# ---------------------------------------------------------------- courses

CORRIDOR_WIDTH = 8.0
CORRIDOR_HEIGHT = 5.0


_SLOTS_BY_LAYOUT = {  # y of (column, bar, window, curved wall)
    "original": (4.5, 12.5, 22.5, 34.5),
    "window-first": (34.5, 12.5, 4.5, 22.5),
    "window-column": (12.5, 22.5, 4.5, 34.5),
}
LAYOUTS = tuple(_SLOTS_BY_LAYOUT)
"""Obstacle orders of the fixed course: AirsimDRL's original one, its variant order, and the original
with the window and the column swapped."""

# The benchmark's course (UAVConfig's defaults are these): see fixed_course for why.
DEFAULT_LAYOUT = "window-column"
CURVED_WALL_GAP = 2.4
CURVED_WALL_RADIUS = 3.5


def fixed_course(width: float = CORRIDOR_WIDTH, height: float = CORRIDOR_HEIGHT, layout: str = DEFAULT_LAYOUT,
                 curved_gap: float = CURVED_WALL_GAP, curved_radius: float = CURVED_WALL_RADIUS) -> Course:
    """The ``corridor`` task's course (the defaults are the benchmark's, as in ``UAVConfig``).

    The four obstacles sit in four slots (4.5, 12.5, 22.5, 34.5 m) in one of three orders:
    ``window-column`` (window, column, bar, curved wall; the benchmark's), ``original`` (AirsimDRL's:
    column, bar, window, curved wall) and ``window-first`` (AirsimDRL's variant: window, bar, curved
    wall, column). The window's hole (2.6 m x 2.0 m, 1.5 .. 3.5 m up) is larger and lower than the
    first version's (2.0 x 1.6 m at 2.2 .. 3.8 m): dense PPO on the JSBSim F450 stopped in front
    of that one (two gates after 110k steps) while it passed it on the kinematic backend by 47k steps.

    Why ``window-column``: with the column first (``original``), a sparse learner drifts past the
    column and under the bar into two gates by chance (sparse PPO: 2 of 5 gates, above the demos);
    behind a full wall whose hole is off the start line, it finds none (0 gates, 200k steps). The
    curved wall's gap is 2.4 m (AirsimDRL-like 1.7 m before): unless the drone arrives lined up
    with the gap, as it does behind the ``original`` window, dense PPO hovered inside the cup.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown course layout {layout!r} (valid: {', '.join(LAYOUTS)})")
    y_column, y_bar, y_window, y_curved = _SLOTS_BY_LAYOUT[layout]
    obstacles = [
        column(y=y_column, x=0.0, radius=0.8, height=height),
        bar(y=y_bar, h=1.5, radius=0.45, width=width, height=height),
        window(y=y_window, hole_x=-1.8, hole_h=2.5, hole_w=2.6, hole_ht=2.0, width=width, height=height),
        curved_wall(y=y_curved, width=width, height=height, gap_side=-1.0, radius=curved_radius, gap=curved_gap),
    ]
    obstacles.sort(key=lambda o: o.y_pass)
    return Course(width, height, obstacles)


SLOTS = (4.5, 12.5, 22.5, 34.5)
"""The y positions of the four obstacle slots (each followed by a gate)."""


def random_course(rng: np.random.Generator, width: float = CORRIDOR_WIDTH,
                  height: float = CORRIDOR_HEIGHT) -> Course:
    """The ``corridor-random`` task: obstacle order, positions and shapes drawn from ``rng``."""
    kinds = ["column", "bar", "window", "curved_wall"]
    order = [kinds[i] for i in rng.permutation(4)]
    obstacles = []
    for slot, kind in zip(SLOTS, order, strict=True):
        y = slot + float(rng.uniform(-0.5, 0.5))
        if kind == "column":
            obstacles.append(column(y, x=float(rng.uniform(-1.5, 1.5)), radius=float(rng.uniform(0.6, 1.1)),
                                    height=height))
        elif kind == "bar":
            obstacles.append(bar(y, h=float(rng.uniform(1.2, 2.2)), radius=float(rng.uniform(0.35, 0.55)),
                                 width=width, height=height))
        elif kind == "window":
            hw, hh = float(rng.uniform(1.6, 2.4)), float(rng.uniform(1.4, 2.0))
            obstacles.append(window(y, hole_x=float(rng.uniform(-width / 2 + hw / 2 + 0.3, width / 2 - hw / 2 - 0.3)),
                                    hole_h=float(rng.uniform(hh / 2 + 0.6, height - hh / 2 - 0.6)),
                                    hole_w=hw, hole_ht=hh, width=width, height=height))
        else:
            obstacles.append(curved_wall(y, width=width, height=height, gap_side=float(rng.choice([-1.0, 1.0])),
                                         radius=float(rng.uniform(3.0, 4.0)), gap=float(rng.uniform(1.5, 2.0))))
    return Course(width, height, obstacles)
