"""A shirt's or polo's collar band: a ring along the neckline, a stand and a fall.

See :func:`collar_band`; :mod:`.mesh` sews it to the garment, :mod:`.sim`
makes it stiffer than the body.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MIN_FALL_EDGE", "PART_CODES", "collar_band"]

#: Least height of the collar's fall's edge over the neckline at rest, metres: two cloth
#: contact radii (:class:`~.sim.SimSettings`), so that no collar starts inside the body.
MIN_FALL_EDGE = 0.006

#: Codes of :attr:`~.mesh.ClothMesh.tri_part`, the parts stiffer than the body (:mod:`.sim`;
#: the part-label image reads its parts per pixel, :mod:`.parts`). The collar's stand and
#: fall along the front's and the back's neckline apart, a stiff flex each, so that no
#: bending hinge spans the corner where the two necklines meet at a shoulder, nor the fold
#: between stand and fall; a t-shirt's rib neck, the waistband of pants and the hems and cuffs,
#: each layer apart (a hinge across the side seam, where the layers meet, starts folded flat).
PART_CODES = {
    "body": 0,
    "collar_stand_front": 1,
    "collar_fall_front": 2,
    "collar_stand_back": 3,
    "collar_fall_back": 4,
    "neckband_front": 5,
    "neckband_back": 6,
    "waistband_front": 7,
    "waistband_back": 8,
    "hem_front": 9,
    "hem_back": 10,
}


def collar_band(
    verts,
    rest,
    paths,
    width: float,
    stand: float,
    row: float = 0.01,
    tilt: float = 0.0,
    front_tilt: float = None,
) -> dict:
    """A collar band sewn along the neckline: a stand rising from it, a fall folded down outward.

    The band runs along every neck path (the front's and the back's neckline,
    which share their ends at the shoulder seams: one closed ring). Across it,
    rows ``row`` apart: the first ``stand`` of its width rises from the
    neckline, leaning ``tilt`` outward (away from the neck opening's centre)
    from the vertical, the rest (the fall) turns over at the top and runs down
    and outward, its edge at a third of the stand's top's height (at least
    :data:`MIN_FALL_EDGE`). This 3D shape is the band's rest shape (its edge
    lengths), so that it stands at the start as a real collar is cut to; its
    bending stiffness (:mod:`.sim`) keeps it so. A collar lying on a table
    as a polo's does is pressed down: leaning out, its ring is low; its front
    leaning in over the opening (``front_tilt`` < 0), the ring is flattened
    and the opening narrow. The front's lean goes over to the back's towards
    the shoulders (``tilt + (front_tilt - tilt) sin(pi s)``, ``s`` from 0 to 1
    along the front neckline), so that the ring is continuous there.

    Parameters
    ----------
    verts : (N, 3) float64
        The garment's vertices at rest, metres.
    rest : (N, 2) float64
        Their pattern positions, metres.
    paths : list of (K,) int
        Neckline vertices of each panel, the front's first.
    width : float
        Band width (stand and fall), metres (> 0).
    stand : float
        Share of the width that stands, in (0, 1).
    row : float
        Largest distance between the band's rows, metres.
    tilt : float
        The stand's lean outward from the vertical, radians, in [0, pi/2).
    front_tilt : float, optional
        The same at the middle of the front's neckline, in (-pi/2, pi/2), negative
        leaning in over the opening (default ``tilt``).

    Returns
    -------
    dict
        ``verts`` (M, 3) and ``rest_xy`` (M, 2) of the new vertices (numbered from N),
        ``tris`` (S, 3) int64 (of the garment's and the new vertices), ``part`` (S,) int8
        (:data:`PART_CODES`: stand or fall, front or back).
    """
    if not width > 0 or not 0 < stand < 1:
        raise ValueError(f"width must be > 0 and stand in (0, 1), got {width!r}, {stand!r}")
    if not 0 <= tilt < np.pi / 2:
        raise ValueError(f"tilt must be in [0, pi/2) radians, got {tilt!r}")
    front_tilt = tilt if front_tilt is None else front_tilt
    if not -np.pi / 2 < front_tilt < np.pi / 2:
        raise ValueError(f"front_tilt must be in (-pi/2, pi/2) radians, got {front_tilt!r}")
    n0 = len(verts)
    ring = np.concatenate(paths)
    centre = rest[ring].mean(0)
    rows = max(3, int(np.ceil(width / row)))
    d = np.linspace(0.0, width, rows + 1)
    hs = stand * width
    fall = width - hs
    new_v, new_r, new_t, part = [], [], [], []
    index = {}
    # Outward: the neckline's normal in the table plane, away from the opening's centre (the
    # mean of both necklines' normals at the shoulder corners they share).
    normal = {}
    ordered = []
    for path in paths:
        path = path[np.argsort(rest[path, 0])]  # shoulder to shoulder
        ordered.append(path)
        tangent = np.gradient(rest[path], axis=0)
        nrm = np.stack([-tangent[:, 1], tangent[:, 0]], 1)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        flip = ((rest[path] - centre) * nrm).sum(1).mean() < 0
        for v, nv in zip(path, -nrm if flip else nrm):
            key = tuple(np.round(rest[v], 9))
            normal[key] = normal.get(key, 0.0) + nv
    for k, path in enumerate(ordered):
        side = "front" if k == 0 else "back"
        s_path = np.linspace(0.0, 1.0, len(path))
        cols = []
        for v, s_v in zip(path, s_path):
            key = tuple(np.round(rest[v], 9))
            if key not in index:
                o = normal[key] / max(np.linalg.norm(normal[key]), 1e-9)
                lean = tilt + (front_tilt - tilt) * np.sin(np.pi * s_v) if k == 0 else tilt
                top = hs * np.cos(lean)  # the stand's top's height over the neckline
                # The fall goes down at the angle that puts its edge at a third of that
                # height, not nearer the body than MIN_FALL_EDGE.
                edge = min(top, max(top / 3.0, MIN_FALL_EDGE))
                sin_a = min(0.95, (top - edge) / max(fall, 1e-9))
                cos_a = np.sqrt(1.0 - sin_a**2)
                ids = [int(v)]
                for dj in d[1:]:
                    up = min(dj, hs)
                    out = max(dj - hs, 0.0)
                    p = verts[v] + [0.0, 0.0, up * np.cos(lean)]
                    p[:2] += o * (up * np.sin(lean) + out * cos_a)
                    p[2] -= out * sin_a
                    ids.append(n0 + len(new_v))
                    new_v.append(p)
                    new_r.append(rest[v] + o * dj)
                index[key] = ids
            cols.append(index[key])
        for i in range(len(path) - 1):
            a, b = cols[i], cols[i + 1]
            for j in range(rows):
                piece = "stand" if d[j + 1] <= hs + 1e-9 else "fall"
                code = PART_CODES[f"collar_{piece}_{side}"]
                new_t += [[a[j], b[j], b[j + 1]], [a[j], b[j + 1], a[j + 1]]]
                part += [code, code]
    return {
        "verts": np.array(new_v, np.float64).reshape(-1, 3),
        "rest_xy": np.array(new_r, np.float64).reshape(-1, 2),
        "tris": np.array(new_t, np.int64).reshape(-1, 3),
        "part": np.array(part, np.int8),
    }
