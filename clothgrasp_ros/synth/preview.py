"""Contact sheet of a dataset: RGB, depth, key-part polygon and grasp points per sample."""

from __future__ import annotations

import os

import numpy as np

__all__ = ["contact_sheet"]


def contact_sheet(samples, out_png, max_samples: int = 9, title: str = None) -> str:
    """Write a PNG with two panels (RGB with labels, depth) per sample.

    Parameters
    ----------
    samples : iterable of clothgrasp_ros.io.dataset.Sample
    out_png : str or os.PathLike
    max_samples : int

    Returns
    -------
    str
        The written path.
    """
    # matplotlib takes ~0.3 s to import: only the contact sheet needs it
    import matplotlib

    matplotlib.use("Agg")
    # matplotlib takes ~0.3 s to import: only the contact sheet needs it
    import matplotlib.pyplot as plt

    samples = [s for _, s in zip(range(int(max_samples)), samples)]
    if not samples:
        raise ValueError(f"{out_png}: no samples to preview")
    ncol = 3
    nrow = int(np.ceil(len(samples) / ncol))
    fig, axes = plt.subplots(nrow, 2 * ncol, figsize=(4.0 * 2 * ncol, 3.1 * nrow), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for i, s in enumerate(samples):
        r, c = divmod(i, ncol)
        a_rgb, a_d = axes[r, 2 * c], axes[r, 2 * c + 1]
        rgb = s.cloud.rgb if s.cloud.rgb is not None else np.zeros(s.cloud.shape + (3,), np.uint8)
        a_rgb.imshow(rgb)
        kp = s.meta.get("keypart") or {}
        ring = list(kp.get("polygon_uv") or [])
        # a textile (class none) or a hidden key part may have no polygon: nothing to draw
        poly = np.asarray(ring + ring[:1], float).reshape(-1, 2)
        style = "-" if kp.get("visible") else "--"
        a_rgb.plot(poly[:, 0], poly[:, 1], style, color="yellow", lw=1.2)
        for gp in s.meta.get("grasp_points", []):
            a_rgb.plot(
                *gp["uv"],
                "o" if gp["visible"] else "x",
                ms=7,
                mfc="none" if gp["visible"] else None,
                mec="red",
                color="red",
                mew=2,
            )
        a_rgb.set_title(f"{s.name} {s.meta['class']}", fontsize=8)
        d = s.cloud.depth
        lo, hi = np.nanpercentile(d, [1, 99]) if np.isfinite(d).any() else (0, 1)
        a_d.imshow(d, cmap="viridis_r", vmin=lo - 0.01, vmax=hi)
        a_d.plot(poly[:, 0], poly[:, 1], style, color="white", lw=0.8)
        for gp in s.meta.get("grasp_points", []):
            a_d.plot(*gp["uv"], "+", color="red", ms=8, mew=1.5)
        gen = s.meta.get("generator", {})
        a_d.set_title(
            f"depth  h={gen.get('camera_height', '?')} m tilt={gen.get('tilt_deg', '?')}",
            fontsize=8,
        )
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(os.fspath(out_png))), exist_ok=True)
    fig.savefig(out_png, dpi=70)
    plt.close(fig)
    return os.fspath(out_png)
