"""Ground truth of a ray-cast cloth: garment mask, visible key part, grasp points.

Every label is read from the triangle a pixel's ray hits: a key
part under a fold or a flap drops out because the ray meets the cloth on
top, and a grasp point is visible when the ray through its pixel meets the
cloth around that point, not some other layer lying over it. (A depth
tolerance marked a towel's corner lying on the table as visible in the
first version.)
"""

from __future__ import annotations

import cv2
import numpy as np

from .mesh import LAYER_CODES, pixel_key
from .raycast import CLOTH, Hits, cast, project

__all__ = ["MIN_KEY_PIXELS", "MIN_KEY_SHARE", "keypart_labels", "grasp_labels"]

#: Least number of key-part pixels in view for the key part to count as visible.
MIN_KEY_PIXELS = 150
#: Least share of the key part's unoccluded image area in view for it to count as visible.
MIN_KEY_SHARE = 0.4


def keypart_labels(mesh, verts, hits: Hits, scene):
    """The visible key part: its pixels, outline polygon and whether it counts as visible.

    Parameters
    ----------
    mesh : ClothMesh
        The rendered (smoothed, subdivided) mesh.
    verts : (N, 3) float64
        Its placed vertices, table frame.
    hits : Hits
    scene : Scene

    Returns
    -------
    pixels : (H, W) bool
        Pixels whose ray hits a key-part triangle first.
    polygon : list of [u, v]
        Outline of the largest connected patch of ``pixels`` (2 decimals), [] when
        it has fewer than 3 points.
    visible : bool
        At least :data:`MIN_KEY_PIXELS` pixels and :data:`MIN_KEY_SHARE` of the
        area the key part would cover with nothing over it.
    share : float
        Visible pixels over that unoccluded area (0 when it is empty).
    """
    pixels = pixel_key(mesh, hits.triangle, hits.bary)
    if not mesh.tri_key.any():
        return pixels, [], False, 0.0
    # The area the key part would cover with nothing over it: its triangles alone.
    sel = np.flatnonzero(mesh.tri_key)
    alone = cast(verts, mesh.tris[sel], scene, table=False)
    t = np.where(alone.triangle >= 0, sel[np.maximum(alone.triangle, 0)], -1)
    area = int(pixel_key(mesh, t, alone.bary).sum())
    n = int(pixels.sum())
    share = n / area if area else 0.0
    visible = n >= MIN_KEY_PIXELS and share >= MIN_KEY_SHARE
    return pixels, _polygon(pixels), bool(visible), float(share)


def _polygon(pixels) -> list:
    img = cv2.morphologyEx(pixels.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    img &= pixels.astype(np.uint8) | cv2.dilate(pixels.astype(np.uint8), np.ones((3, 3)))
    cnts = cv2.findContours(img, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
    if not cnts:
        return []
    cnt = max(cnts, key=cv2.contourArea)
    cnt = cv2.approxPolyDP(cnt, 1.0, True).reshape(-1, 2)
    if len(cnt) < 3:
        return []
    return [[round(float(u), 2), round(float(v), 2)] for u, v in cnt]


def grasp_labels(mesh, verts, hits: Hits, scene, reach: float = 0.02) -> list:
    """The ground-truth grasp points with their visibility.

    A point is visible when it projects inside the image and the triangle hit
    at its pixel is of the garment's body (not the collar) and the hit lies
    within ``reach`` of the point on the pattern (rest coordinates interpolated
    in the triangle), so a fold or the collar lying over it hides it whatever
    the depth gap.

    Parameters
    ----------
    mesh : ClothMesh
    verts : (N, 3) float64
        Placed vertices, table frame.
    hits : Hits
    scene : Scene
    reach : float
        Metres on the pattern (default 2 cm: a pixel is about 2 mm at 1 m, the rest
        is the smoothing's slack).

    Returns
    -------
    list of dict
        ``{"uv": [u, v], "xyz": [x, y, z], "visible": bool}`` per grasp vertex
        (camera frame, metres; pixels 2 decimals, metres 5).
    """
    cam = scene.camera
    if not np.isfinite(reach) or reach <= 0:
        raise ValueError(f"reach must be a positive number of metres, got {reach!r}")
    out = []
    if len(mesh.grasp) == 0:
        return out
    pc, uv = project(scene, verts[mesh.grasp])
    for k, g in enumerate(mesh.grasp):
        u, v = uv[k]
        in_view = 0 <= u <= cam.width - 1 and 0 <= v <= cam.height - 1
        seen = False
        if in_view:
            ui, vi = int(round(u)), int(round(v))
            tri = hits.triangle[vi, ui]
            # The collar is sewn to the neck's ends: lying over one, it hides it.
            if hits.geometry[vi, ui] == CLOTH and mesh.tri_layer[tri] != LAYER_CODES["collar"]:
                # Where on the pattern the ray meets the cloth: the point's own place, or not.
                at = (mesh.rest_xy[mesh.tris[tri]] * hits.bary[vi, ui][:, None]).sum(0)
                seen = bool(np.linalg.norm(at - mesh.rest_xy[g]) <= reach)
        out.append(
            {
                "uv": [round(float(u), 2), round(float(v), 2)],
                "xyz": [round(float(x), 5) for x in pc[k]],
                "visible": seen,
            }
        )
    return out
