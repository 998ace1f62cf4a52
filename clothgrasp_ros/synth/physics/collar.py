"""A shirt's or polo's collar band: a ring along the neckline, a stand and a fall.

See :func:`collar_band`; :mod:`.mesh` sews it to the garment, :mod:`.sim`
makes it stiffer than the body.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PART_CODES", "collar_band"]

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


def collar_band(verts, rest, paths, width: float, stand: float, row: float = 0.01) -> dict:
    """A collar band sewn along the neckline: a stand rising from it, a fall folded down outward.

    The band runs along every neck path (the front's and the back's neckline,
    which share their ends at the shoulder seams: one closed ring). Across it,
    rows ``row`` apart: the first ``stand`` of its width rises vertically from
    the neckline, the rest (the fall) turns over at the top and runs down and
    outward (away from the neck opening's centre), its edge at a third of the
    stand's height. This 3D shape is the band's rest shape (its edge lengths),
    so that it stands at the start as a real collar is cut to; its bending
    stiffness (:mod:`.sim`) keeps it up.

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

    Returns
    -------
    dict
        ``verts`` (M, 3) and ``rest_xy`` (M, 2) of the new vertices (numbered from N),
        ``tris`` (S, 3) int64 (of the garment's and the new vertices), ``part`` (S,) int8
        (:data:`PART_CODES`: stand or fall, front or back).
    """
    if not width > 0 or not 0 < stand < 1:
        raise ValueError(f"width must be > 0 and stand in (0, 1), got {width!r}, {stand!r}")
    n0 = len(verts)
    ring = np.concatenate(paths)
    centre = rest[ring].mean(0)
    rows = max(3, int(np.ceil(width / row)))
    d = np.linspace(0.0, width, rows + 1)
    hs = stand * width
    fall = width - hs
    # The fall goes down at the angle that puts its edge at a third of the stand's height.
    sin_a = min(0.95, (2.0 / 3.0) * hs / max(fall, 1e-9))
    cos_a = np.sqrt(1.0 - sin_a**2)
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
        cols = []
        for v in path:
            key = tuple(np.round(rest[v], 9))
            if key not in index:
                o = normal[key] / max(np.linalg.norm(normal[key]), 1e-9)
                ids = [int(v)]
                for dj in d[1:]:
                    up = min(dj, hs)
                    out = max(dj - hs, 0.0)
                    p = verts[v] + [0.0, 0.0, up]
                    p[:2] += o * out * cos_a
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
