"""Where a cloth is folded before it is let go: fold lines and the fold itself.

A fold line is ``(n, c)``: the points ``p`` with ``n . p_xy = c`` (``n`` a
unit vector in the table plane, metres). The part beyond it (``n . p_xy > c``)
turns over onto the rest (:func:`rod_fold`), an isometry of each layer, so
the simulation starts without stretched edges.

The positions are those of :class:`~.mesh.ClothMesh` at rest: the garment
frame of :mod:`~.patterns` (x left-right, y from the neck or waist toward the
hem), table at z = 0.
"""

from __future__ import annotations

import numpy as np

__all__ = ["rod_fold", "rotz", "fold_line", "laundry_lines", "LAUNDRY_KINDS"]

#: What :func:`laundry_lines` folds: tops, pants and the textiles.
LAUNDRY_KINDS = ("shirt", "tshirt", "pants", "towel", "napkin", "blanket")


def rod_fold(p, n, c, rod):
    """Fold the points ``p`` (N, 3) beyond the line ``n . xy = c`` back over it, around a rod.

    A point at in-plane distance ``s`` beyond the line and height ``z`` turns on
    a circle of radius ``zc - z`` around a rod at height ``zc`` (above the
    highest point by ``rod``) for an arc length ``s``, then lies flat on the
    other side: an isometry of each layer.
    """
    p = p.copy()
    zc = p[:, 2].max() + rod
    s = p[:, :2] @ n - c
    moving = s > 0
    rho = zc - p[moving, 2]
    sm = s[moving]
    ang = np.minimum(sm / rho, np.pi)
    rest = np.maximum(sm - np.pi * rho, 0.0)
    base = p[moving, :2] - sm[:, None] * n  # the foot on the fold line
    along = rho * np.sin(ang) - rest
    p[moving, :2] = base + along[:, None] * n
    p[moving, 2] = zc - rho * np.cos(ang)
    return p


def rotz(p, theta, centre):
    """The points ``p`` (N, 3) turned by ``theta`` (radians) about a vertical axis at ``centre``."""
    c, s = np.cos(theta), np.sin(theta)
    q = p.copy()
    d = p[:, :2] - centre
    q[:, 0] = centre[0] + c * d[:, 0] - s * d[:, 1]
    q[:, 1] = centre[1] + s * d[:, 0] + c * d[:, 1]
    return q


def fold_line(rest_xy, rng, hide_key=None, flap=(0.6, 0.8)):
    """A random fold line ``(n, c)`` through the cloth (or one folding the hem over the key part)."""
    if hide_key is not None:
        # Fold the far part (hem, legs) up over the neck or waist: the line across the
        # garment between the key part's band and half-way to the hem.
        ang = np.radians(90.0 + rng.normal(0.0, 6.0))
        n = np.array([np.cos(ang), np.sin(ang)])
        proj = rest_xy @ n
        key = rest_xy[hide_key] @ n
        lo, hi = key.max() + 0.02, 0.5 * (proj.max() + key.min()) - 0.01
        return n, rng.uniform(lo, max(lo, hi))
    ang = rng.uniform(-np.pi, np.pi)
    n = np.array([np.cos(ang), np.sin(ang)])
    proj = rest_xy @ n
    # A flap of a fifth to two fifths of the cloth (version 2's, a third to two thirds, left
    # too little of the garments in view).
    return n, rng.uniform(np.quantile(proj, flap[0]), np.quantile(proj, flap[1]))


def _line(angle_deg, through, rng, jitter_deg=4.0):
    """The line of normal ``angle_deg`` (give or take ``jitter_deg``) through the point ``through``."""
    a = np.radians(angle_deg + rng.normal(0.0, jitter_deg))
    n = np.array([np.cos(a), np.sin(a)])
    return n, float(n @ np.asarray(through, np.float64))


def laundry_lines(xy, key, pattern, rng: np.random.Generator) -> list:
    """The fold lines of a cloth folded as laundry is, its key part left in view.

    A top has one or both sides folded in along the body (the sleeve over the
    front, the line between the collar's or neck's end and the side seam),
    then in half the scenes its hem folded up over the lower body; pants have
    one leg laid over the other in half the scenes, their legs folded up below
    the waist in the others (or after it, in half of those); a textile is
    folded in half along one of its sides, and in half the scenes in half
    again along the other.

    Parameters
    ----------
    xy : (N, 2) float64
        Positions at rest, metres, garment frame (:mod:`~.patterns`).
    key : (N,) bool
        The key part's vertices (none for a textile).
    pattern : Pattern
        The cloth's pattern (:func:`~.patterns.make_pattern`): its kind, one of
        :data:`LAUNDRY_KINDS`, and a top's drawn half width.
    rng : numpy.random.Generator

    Returns
    -------
    list of (n, c)
        The lines in the order they are folded. Each later line is drawn on the
        rest positions too; a fold moves what lies beyond it across the line, so
        the lines here cross the sides, hem or legs only where a fold before
        did not move them (across y for the sides' folds along x).
    """
    kind = getattr(pattern, "kind", None)
    if kind not in LAUNDRY_KINDS:
        raise ValueError(f"pattern.kind must be one of {LAUNDRY_KINDS}, got {kind!r}")
    xy = np.asarray(xy, np.float64)
    key = np.asarray(key, bool)
    x, y = xy[:, 0], xy[:, 1]
    y0, y1 = float(y.min()), float(y.max())
    lines = []
    if kind in ("shirt", "tshirt"):
        hw = float(pattern.params["half_width"])  # the chest's (a long sleeve hangs beside it)
        neck = float(np.abs(x[key]).max()) if key.any() else 0.0
        rows = y <= (y[key].max() if key.any() else y0) + 0.02  # the neck's rows
        sides = rng.random(2) < 0.75
        if not sides.any():
            sides[rng.integers(2)] = True
        for sign, fold in zip((1.0, -1.0), sides):
            if fold:
                # The shoulder beyond the line lands as far inside it: keep it off the neck
                # (at c = 0.45 hw it covered up to 70 % of a t-shirt's rib neck).
                reach = float((sign * x[rows]).max())
                lo = max(neck + 0.02, 0.45 * hw, 0.5 * (reach + neck) + 0.01)
                c = rng.uniform(lo, max(lo + 0.03, 0.9 * hw))
                lines.append(_line(0.0 if sign > 0 else 180.0, (sign * c, 0.0), rng))
        if rng.random() < 0.5:
            lines.append(_line(90.0, (0.0, y0 + rng.uniform(0.6, 0.78) * (y1 - y0)), rng))
    elif kind == "pants":
        over = rng.random() < 0.5
        if over:
            sign = rng.choice([-1.0, 1.0])
            lines.append(_line(0.0 if sign > 0 else 180.0, (rng.uniform(-0.02, 0.02), 0.0), rng))
        if not over or rng.random() < 0.5:
            # Below the waist's band: the legs' flap lands from a fifth of the length down.
            lines.append(_line(90.0, (0.0, y0 + rng.uniform(0.6, 0.78) * (y1 - y0)), rng))
    else:
        centre = 0.5 * (xy.min(0) + xy.max(0))
        first = int(rng.integers(2))  # fold across x (left over right) or across y
        axes = [first] if rng.random() < 0.5 else [first, 1 - first]
        for axis in axes:
            sign = rng.choice([-1.0, 1.0])
            angle = (0.0 if axis == 0 else 90.0) + (0.0 if sign > 0 else 180.0)
            through = centre.copy()
            through[axis] += rng.normal(0.0, 0.01)
            lines.append(_line(angle, through, rng, jitter_deg=2.0))
    return lines
