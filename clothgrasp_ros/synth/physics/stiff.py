"""The stiff parts' bending flexes: collar, rib neck, waistband, hems (see :func:`stiff_flexes`).

:mod:`.sim` puts them in the cloth's MuJoCo model, beside the cloth's own flex.
"""

from __future__ import annotations

import numpy as np

from .collar import PART_CODES

__all__ = ["MIN_STIFF_AREA", "stiff_flexes"]

#: Least area of a triangle in a stiff part's bending flex, m^2 (1 mm^2; a triangle of the
#: 4 cm mesh has about 700 mm^2).
MIN_STIFF_AREA = 1e-6


def stiff_flexes(mesh, settings, skip=()) -> str:
    """Bending-only flexes over the stiff parts (collar, rib neck, waistband, hems), on the cloth's bodies.

    They share the cloth's vertex bodies (``cloth_i``) and add plate bending
    to their triangles alone (no contact, no mass, no edge constraints: the
    cloth flex has those). Stand and fall, front and back are flexes apart
    (:data:`~.mesh.PART_CODES`), so that the fold between stand and fall, the
    seam to the neckline and the shoulder corners bend freely: MuJoCo's
    bending rests flat, and a hinge across a shoulder's corner starts bent by
    up to 60 degrees (the simulation diverged on 2 of 6 shirts with it).
    """

    if mesh.tri_part is None:
        return ""
    young = {
        "collar": settings.collar_young,
        "neckband": settings.rib_young,
        "waistband": settings.waistband_young,
        "hem": settings.hem_young,
    }
    # Slivers (the body's mesh has a few along its outline, of no area) bend nothing and
    # made the bending diverge at the first step (a hem strip): they stay in the cloth only.
    p = mesh.verts[mesh.tris]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    part = np.where(area > MIN_STIFF_AREA, mesh.tri_part, PART_CODES["body"])
    out = []
    for name, code in PART_CODES.items():
        e = young.get(name.split("_")[0], 0.0)
        tris = mesh.tris[part == code]
        if code == PART_CODES["body"] or e <= 0 or len(tris) < 2 or name in skip:
            continue
        ids, local = np.unique(tris, return_inverse=True)
        bodies = " ".join(f"cloth_{int(i)}" for i in ids)
        zeros = " ".join(["0 0 0"] * len(ids))
        elems = " ".join(str(int(i)) for i in local.ravel())
        out.append(
            f"""    <flex name="{name}" dim="2" radius="{settings.radius}" body="{bodies}"
          vertex="{zeros}" element="{elems}">
      <contact contype="0" conaffinity="0"/>
      <elasticity young="{e}" poisson="0.3"
                  thickness="{settings.collar_thickness}" elastic2d="bend" damping="0.002"/>
    </flex>"""
        )
    if not out:
        return ""
    return "  <deformable>\n" + "\n".join(out) + "\n  </deformable>"
