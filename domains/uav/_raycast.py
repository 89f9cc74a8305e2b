"""The range fan's inner loop, compiled with numba (imported by ``RayCaster`` on first use).

The numpy formulation in ``RayCaster.cast_reference`` is the same arithmetic, spread over a dozen
small array calls whose overhead dominates: a cast through this kernel took 6.5 us against the
reference's 23 us here (most of the 6.5 is the call's argument dispatch). The tests hold the two
to 1e-9 m at thousands of random points of every course.
"""

from __future__ import annotations

import math

import numba


@numba.njit(cache=True, nogil=True)
def cast_into(g, a, n_slabs: int, n_parts: int, n_rays: int, ox: float, oy: float, oh: float,
              max_range: float, low: float, scale: float, out) -> None:  # pragma: no cover - compiled
    """``out[r] = max(range_r, low) * scale`` for every ray ``r``.

    ``g`` (2*S*P*n,) and ``a`` (2*S*P*n, 3) hold the slab crossings ``t = g - a @ origin`` in the
    order (near/far, slab, part, ray), far crossings negated; part 0 is the corridor's interior,
    which bounds a ray by its exit, the others are obstacles, which stop it at their entry.
    """
    per_half = n_slabs * n_parts * n_rays
    per_slab = n_parts * n_rays
    for r in range(n_rays):
        best = max_range
        for p in range(n_parts):
            near = -math.inf
            neg_far = -math.inf
            for s in range(n_slabs):
                i = s * per_slab + p * n_rays + r
                v = g[i] - (a[i, 0] * ox + a[i, 1] * oy + a[i, 2] * oh)
                if v > near:
                    near = v
                j = per_half + i
                w = g[j] - (a[j, 0] * ox + a[j, 1] * oy + a[j, 2] * oh)
                if w > neg_far:
                    neg_far = w
            if p == 0:
                t = -neg_far  # the interior counts by its exit
            else:
                t = near if near > 0.0 else 0.0
                if t + neg_far > 0.0:  # missed: entry after exit, or exit behind
                    t = max_range
            if t < best:
                best = t
        out[r] = (best if best > low else low) * scale
