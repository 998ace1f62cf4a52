"""Synthetic garment scenes with ground truth (``clothgrasp synth``).

Modules
-------
garments
    2D outlines and base relief of a shirt, a t-shirt and pants on a metric grid.
relief
    Crumpling, wrinkle ridges and partial fold-overs.
textiles
    Towels, napkins and blankets (class ``none``: no key part), folded once or twice.
hidden
    Garments whose key part lies under a fold or out of view.
appearance
    Fabric colours and textures, shading, table colours.
plan
    Which sample of a dataset shows what (``--textiles``, ``--hidden``).
render
    Camera and table pose; per-pixel ray casting of the height field.
sensor
    Kinect-class sensor model fit to ``shared/realdata`` and the statistics used to check it.
generator
    One labelled sample (:func:`make_sample`) and a dataset folder (:func:`generate_dataset`).
preview
    Contact-sheet PNG of a dataset.
physics
    ``synth --engine physics``: MuJoCo-simulated garments ray cast with this sensor
    model (needs the ``physics`` extra; imported only when used).
"""

from .generator import FORMAT, SynthConfig, generate_dataset, make_sample, sample_seed

__all__ = ["FORMAT", "SynthConfig", "generate_dataset", "make_sample", "sample_seed"]
