"""Two-layer triangle meshes of a pattern, their labels, and smoothing of the settled mesh.

A garment's front and back panels (:mod:`.patterns`) are triangulated apart
(Delaunay of a hexagonal grid and of the outline sampled every ``spacing``
metres) and joined where they are sewn: the points sampled on a seam edge
are the same in both panels and become one vertex, so the garment is a
closed bag open at its neck, hem, cuffs or waist, as a real one. A shirt's
collar is a band sewn along the whole neckline (:mod:`.collar`): a stand
rising from the neckline and a fall folded down over it and outward, a
ring around the neck opening as on a polo lying on a table.

Labels are per vertex (part, key part) and per triangle (layer, key part:
the majority of its vertices), so that a pixel gets the label of the
triangle its ray hits: a band hidden under a fold drops out of the view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path
from scipy.sparse import coo_matrix
from scipy.spatial import Delaunay, cKDTree

from .collar import PART_CODES, collar_band
from .patterns import KEY_OPENING, Pattern

__all__ = [
    "ClothMesh",
    "pixel_key",
    "pixel_hem",
    "build_mesh",
    "subdivide",
    "taubin_smooth",
    "LAYER_CODES",
    "PART_CODES",
    "HEM_BAND",
]

#: Codes of :attr:`ClothMesh.tri_layer`.
LAYER_CODES = {"front": 0, "back": 1, "collar": 2}
#: Width of the hem band along a hem or cuff opening, metres.
HEM_BAND = 0.02


@dataclass
class ClothMesh:
    """A cloth as a triangle mesh with labels.

    Attributes
    ----------
    verts : (N, 3) float64
        Positions, metres (at rest: the flat layers stacked ``gap`` apart, z up).
    rest_xy : (N, 2) float64
        Each vertex's position on its pattern, metres (textures are drawn there).
    tris : (T, 3) int64
        Vertex indices; a front triangle's normal points up at rest (outside of
        the garment), a back triangle's down.
    tri_layer : (T,) int8
        :data:`LAYER_CODES`.
    key_dist : (N,) float64
        Distance on the pattern from each vertex to the key part's opening, metres
        (0 for the opening seen through the neck and for the collar, capped at 1).
        The key part is where it is below ``band``: a pixel's value interpolates
        its hit triangle's vertices (:func:`pixel_key`).
    band : float
        Width of the key part's band, metres (0: no key part).
    grasp : (G,) int64
        Vertices of the ground-truth grasp points.
    spacing : float
        Edge length the mesh was built with, metres.
    tri_part : (T,) int8
        :data:`~.collar.PART_CODES`: the collar's stand and fall, a t-shirt's rib neck,
        the waistband of pants and the hems and cuffs, each layer apart (stiffer,
        :mod:`.sim`).
    hem_dist : (N,) float64
        Distance on the pattern to the nearest hem or cuff opening, metres (capped at
        1; the hem is where it is below :data:`HEM_BAND`, :func:`pixel_hem`).
    """

    verts: np.ndarray
    rest_xy: np.ndarray
    tris: np.ndarray
    tri_layer: np.ndarray
    key_dist: np.ndarray
    band: float
    grasp: np.ndarray
    spacing: float
    tri_part: np.ndarray = None
    hem_dist: np.ndarray = None

    def __post_init__(self):
        if self.tri_part is None:
            self.tri_part = np.zeros(len(self.tris), np.int8)
        if self.hem_dist is None:
            self.hem_dist = np.ones(len(self.verts))

    @property
    def vert_key(self) -> np.ndarray:
        """(N,) bool: vertices of the key part."""
        return self.key_dist < self.band

    @property
    def tri_key(self) -> np.ndarray:
        """(T,) bool: triangles that reach into the key part (one vertex in it)."""
        return self.key_dist[self.tris].min(1) < self.band


def pixel_key(mesh: ClothMesh, triangle, bary) -> np.ndarray:
    """Whether each hit (triangle (...,) int, barycentric weights (..., 3)) lies on the key part."""
    t = mesh.tris[np.maximum(triangle, 0)]
    d = (mesh.key_dist[t] * bary).sum(-1)
    return (triangle >= 0) & (d < mesh.band)


def pixel_hem(mesh: ClothMesh, triangle, bary) -> np.ndarray:
    """Whether each hit (triangle (...,) int, barycentric weights (..., 3)) lies on a hem band."""
    t = mesh.tris[np.maximum(triangle, 0)]
    d = (mesh.hem_dist[t] * bary).sum(-1)
    return (triangle >= 0) & (d < HEM_BAND)


def _seg_dist(p, a, b):
    """(N,) distance of points ``p`` (N, 2) to the segments ``a -> b`` (E, 2), the nearest."""
    ab = b - a
    t = ((p[:, None, :] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12)
    t = np.clip(t, 0.0, 1.0)
    q = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(p[:, None, :] - q, axis=-1).min(1)


def _triangulate(xy, tags, spacing):
    """Triangulate one panel: points (P, 2), their seam flags (P,), opening tags, triangles."""
    k = len(xy)
    pts, seam, tag = [], [], []
    for i in range(k):
        a, b = xy[i], xy[(i + 1) % k]
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        for j in range(n):
            pts.append(a + (b - a) * j / n)
            # An outline corner lies on two edges: a seam's end is sewn too.
            seam.append(tags[i] == "seam" or (j == 0 and tags[i - 1] == "seam"))
            tag.append(tags[i])
    boundary = np.array(pts)
    lo, hi = xy.min(0), xy.max(0)
    dy = spacing * np.sqrt(3.0) / 2.0
    rows = np.arange(lo[1], hi[1] + dy, dy)
    grid = np.concatenate(
        [
            np.stack([xs, np.full_like(xs, y)], 1)
            for r, y in enumerate(rows)
            for xs in [np.arange(lo[0] + (r % 2) * spacing / 2, hi[0], spacing)]
        ]
    )
    path = Path(xy)
    inside = path.contains_points(grid)
    grid = grid[inside]
    a, b = xy, np.roll(xy, -1, 0)
    grid = grid[_seg_dist(grid, a, b) > 0.55 * spacing]
    allp = np.concatenate([boundary, grid], 0)
    tri = Delaunay(allp).simplices
    keep = path.contains_points(allp[tri].mean(1))
    tri = tri[keep]
    nb = len(boundary)
    seam = np.concatenate([np.array(seam), np.zeros(len(grid), bool)])
    tag = np.array(tag + [""] * len(grid), dtype=object)
    return allp, seam, tag, tri, nb


def _orient(tri, xy, up: bool):
    """Triangles ordered so that their 2D signed area is positive (``up``) or negative."""
    p = xy[tri]
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    flip = (area < 0) if up else (area > 0)
    tri = tri.copy()
    tri[flip] = tri[flip][:, ::-1]
    return tri


def build_mesh(pattern: Pattern, spacing: float, gap: float = 0.006) -> ClothMesh:
    """Mesh a pattern: front and back layers joined at the seams, labelled.

    Parameters
    ----------
    pattern : Pattern
    spacing : float
        Target edge length, metres (> 0.005).
    gap : float
        Height of the front layer over the back one at rest, metres (at least the
        cloth's contact thickness, so the layers start apart).

    Returns
    -------
    ClothMesh
    """
    if not isinstance(pattern, Pattern):
        raise TypeError(f"pattern must be a Pattern, got {type(pattern).__name__}")
    if not np.isfinite(spacing) or spacing <= 0.005:
        raise ValueError(f"spacing must be above 0.005 m, got {spacing!r}")
    key_tag = KEY_OPENING.get(pattern.kind)
    panels = pattern.panels
    fp, fseam, ftag, ftri, fnb = _triangulate(panels[0].xy, panels[0].tags, spacing)
    verts = [np.c_[fp, np.full(len(fp), gap if len(panels) > 1 else 0.0)]]
    rest = [fp]
    layer_of_vert = [np.zeros(len(fp), np.int8)]
    tris = [_orient(ftri, fp, True)]
    layers = [np.zeros(len(ftri), np.int8)]
    key_dist = [np.full(len(fp), np.inf)]
    if key_tag is not None:
        key_dist[0] = _dist_to_tag(fp, ftag, key_tag)
    hem_dist = [_dist_to_tag(fp, ftag, ("hem", "cuff"))]
    behind = [np.zeros(len(fp), bool)]  # back cloth seen through the front's neck cut-out
    n = len(fp)
    if len(panels) > 1:
        bp, bseam, btag, btri, bnb = _triangulate(panels[1].xy, panels[1].tags, spacing)
        # Sew: a back seam point is the front's point at the same place.
        tree = cKDTree(fp[fseam])
        d, j = tree.query(bp)
        shared = bseam & (d < 1e-9)
        index = np.empty(len(bp), np.int64)
        index[shared] = np.flatnonzero(fseam)[j[shared]]
        own = ~shared
        index[own] = n + np.arange(own.sum())
        verts[0][index[shared], 2] = gap / 2.0
        verts.append(np.c_[bp[own], np.zeros(own.sum())])
        rest.append(bp[own])
        layer_of_vert.append(np.ones(own.sum(), np.int8))
        tris.append(index[_orient(btri, bp, False)])
        layers.append(np.ones(len(btri), np.int8))
        bd = _dist_to_tag(bp, btag, key_tag)
        hd = _dist_to_tag(bp, btag, ("hem", "cuff"))
        hem_dist[0][index[shared]] = np.minimum(hem_dist[0][index[shared]], hd[shared])
        hem_dist.append(hd[own])
        key_dist[0][index[shared]] = np.minimum(key_dist[0][index[shared]], bd[shared])
        # Back cloth seen through the front's neck cut-out: the key part's opening.
        # Not the back's points on the front's outline (a cuff's, whose edge is an opening of
        # both panels, not sewn): Path calls some of them outside, and they were the neck's.
        outline = panels[0].xy
        off = _seg_dist(bp[own], outline, np.roll(outline, -1, axis=0)) > 1e-6
        through = ~Path(outline).contains_points(bp[own]) & off
        key_dist.append(np.where(through, 0.0, bd[own]))
        behind.append(through)
        n += own.sum()
        back_neck = [index[_opening(btag, bnb, key_tag)]]
    verts = np.concatenate(verts)
    rest = np.concatenate(rest)
    tris = np.concatenate(tris)
    layers = np.concatenate(layers)
    key_dist = np.minimum(np.concatenate(key_dist), 1.0)
    hem_dist = np.minimum(np.concatenate(hem_dist), 1.0)
    behind = np.concatenate(behind)
    parts = np.zeros(len(tris), np.int8)
    if pattern.collar > 0:
        front_neck = _opening(ftag, fnb, key_tag)
        band = collar_band(
            verts, rest, [front_neck] + back_neck, pattern.collar, pattern.collar_stand
        )
        n0 = len(verts)
        verts = np.concatenate([verts, band["verts"]])
        rest = np.concatenate([rest, band["rest_xy"]])
        tris = np.concatenate([tris, band["tris"]])
        layers = np.concatenate(
            [layers, np.full(len(band["tris"]), LAYER_CODES["collar"], np.int8)]
        )
        parts = np.concatenate([parts, band["part"]])
        # The collar and the neckline it is sewn to are key part, whatever the band distance.
        key_dist = np.concatenate([key_dist, np.zeros(len(verts) - n0)])
        key_dist[np.concatenate([front_neck] + back_neck)] = 0.0
        hem_dist = np.concatenate([hem_dist, np.ones(len(verts) - n0)])
    # A t-shirt's rib neck and the waistband of pants: the triangles that reach into their
    # band (one row at the simulation's spacing), layer by layer; not the back's cloth seen
    # through a t-shirt's neck cut-out.
    rib = {"tshirt": "neckband", "pants": "waistband"}.get(pattern.kind)
    if rib is not None:
        if key_tag != "neck":
            behind[:] = False
        inband = (key_dist[tris] < pattern.band).any(1) & ~behind[tris].any(1)
        for layer in ("front", "back"):
            parts[inband & (layers == LAYER_CODES[layer])] = PART_CODES[f"{rib}_{layer}"]
    # Hems and cuffs: a turned-up double layer, stiffer than the body (:mod:`.sim`): the
    # triangles that reach into the hem band, layer by layer, where no other part is.
    inhem = (hem_dist[tris] < HEM_BAND).any(1) & (parts == PART_CODES["body"])
    inhem &= layers != LAYER_CODES["collar"]
    for layer in ("front", "back"):
        parts[inhem & (layers == LAYER_CODES[layer])] = PART_CODES[f"hem_{layer}"]
    # Drop the points no triangle kept (an outline point beside a sliver the centroid test
    # removed): MuJoCo's flexcomp leaves them out, and its vertices must be the mesh's.
    used = np.unique(tris)
    if len(used) < len(verts):
        remap = np.full(len(verts), -1, np.int64)
        remap[used] = np.arange(len(used))
        tris = remap[tris]
        verts, rest, key_dist = verts[used], rest[used], key_dist[used]
        hem_dist = hem_dist[used]
    # On the body: the collar's pattern places (unrolled outward) overlap the shoulders'.
    body = np.unique(tris[layers != LAYER_CODES["collar"]])
    grasp = np.array(
        [int(body[np.argmin(np.linalg.norm(rest[body] - g, axis=1))]) for g in pattern.grasp_xy],
        np.int64,
    )
    return ClothMesh(
        verts=verts,
        rest_xy=rest,
        tris=tris.astype(np.int64),
        tri_layer=layers,
        key_dist=key_dist,
        band=float(pattern.band),
        grasp=grasp,
        spacing=float(spacing),
        tri_part=parts,
        hem_dist=hem_dist,
    )


def _opening(tags, nb, key_tag) -> np.ndarray:
    """Outline points of an opening, both its ends included (a point is tagged by the edge it
    starts: the opening's last point, where a seam starts, is the seam's)."""
    on = np.asarray(tags[:nb] == key_tag)
    return np.flatnonzero(on | np.roll(on, 1))


def _dist_to_tag(p, tags, key_tag):
    """(P,) distance of each point to the outline points tagged ``key_tag`` (a tag or a tuple
    of tags; inf when none)."""
    want = np.isin(tags, list(key_tag) if isinstance(key_tag, tuple) else [key_tag])
    if key_tag is None or not np.any(want):
        return np.full(len(p), np.inf)
    return cKDTree(p[want]).query(p)[0]


def _edges(tris):
    e = np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0, return_inverse=True)


def subdivide(mesh: ClothMesh, verts=None) -> ClothMesh:
    """Split every triangle into four at its edge midpoints (labels kept, vertices first).

    Parameters
    ----------
    mesh : ClothMesh
    verts : (N, 3) ndarray, optional
        Positions to use instead of ``mesh.verts`` (the settled ones).

    Returns
    -------
    ClothMesh
        With ``N + E`` vertices (E edges) and ``4 T`` triangles; the original
        vertices keep their indices, so ``grasp`` is unchanged.
    """
    v = mesh.verts if verts is None else np.asarray(verts, np.float64)
    edges, inv = _edges(mesh.tris)
    n, t = len(v), len(mesh.tris)
    mid = n + inv.reshape(3, t).T  # (T, 3) midpoints of edges 01, 12, 20
    a, b, c = mesh.tris.T
    m01, m12, m20 = mid.T
    tris = np.concatenate(
        [
            np.stack([a, m01, m20], 1),
            np.stack([m01, b, m12], 1),
            np.stack([m20, m12, c], 1),
            np.stack([m01, m12, m20], 1),
        ]
    )
    ev = 0.5 * (v[edges[:, 0]] + v[edges[:, 1]])
    er = 0.5 * (mesh.rest_xy[edges[:, 0]] + mesh.rest_xy[edges[:, 1]])
    ek = 0.5 * (mesh.key_dist[edges[:, 0]] + mesh.key_dist[edges[:, 1]])
    eh = 0.5 * (mesh.hem_dist[edges[:, 0]] + mesh.hem_dist[edges[:, 1]])
    return ClothMesh(
        verts=np.concatenate([v, ev]),
        rest_xy=np.concatenate([mesh.rest_xy, er]),
        tris=tris,
        tri_layer=np.tile(mesh.tri_layer, 4),
        key_dist=np.concatenate([mesh.key_dist, ek]),
        band=mesh.band,
        grasp=mesh.grasp,
        spacing=mesh.spacing / 2.0,
        tri_part=np.tile(mesh.tri_part, 4),
        hem_dist=np.concatenate([mesh.hem_dist, eh]),
    )


def taubin_smooth(verts, tris, iterations: int = 6, lam: float = 0.5, mu: float = -0.53):
    """Taubin's low-pass smoothing of a mesh (Laplacian steps ``lam`` then ``mu``).

    Removes the faceting and the too-sharp creases of the simulated cloth without the shrinking of plain Laplacian
    smoothing.

    Parameters
    ----------
    verts : (N, 3) float64
        Metres.
    tris : (T, 3) int
    iterations : int
        Pairs of steps (>= 0).
    lam, mu : float
        Step sizes, ``0 < lam < -mu``.

    Returns
    -------
    (N, 3) float64
    """

    if int(iterations) < 0:
        raise ValueError(f"iterations must be >= 0, got {iterations!r}")
    v = np.array(verts, np.float64)
    edges, inv = _edges(np.asarray(tris))
    n = len(v)
    # A vertex on the cloth's edge (an opening, a hem) moves along that edge only: with all
    # its neighbours the edge between two vertices bulged out (a scalloped outline).
    uses = np.bincount(inv.ravel(), minlength=len(edges))
    rim = edges[uses == 1]
    on_rim = np.zeros(n, bool)
    on_rim[rim.ravel()] = True
    edges = edges[~(on_rim[edges[:, 0]] & on_rim[edges[:, 1]]) | (uses == 1)]
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    inward = on_rim[i] & ~on_rim[j]  # a rim vertex averages over its rim neighbours alone
    i, j = i[~inward], j[~inward]
    adj = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n)).tocsr()
    deg = np.asarray(adj.sum(1)).ravel()
    deg[deg == 0] = 1.0
    for _ in range(int(iterations)):
        for step in (lam, mu):
            v = v + step * (adj @ v / deg[:, None] - v)
    return v
