"""Physically simulated garments (``clothgrasp synth --engine physics``).

Needs MuJoCo (the ``physics`` extra: ``pip install 'clothgrasp_ros[physics]'``);
importing this package does not, running a simulation does
(:func:`.sim.require_mujoco`).

Modules
-------
patterns
    Sewing patterns: front and back panels with seams and openings; textiles.
mesh
    Two-layer triangle meshes sewn at the seams, labels, subdivision and smoothing.
sim
    Starting poses (dropped, dragged, folded) and the MuJoCo flex simulation.
raycast
    Camera and cloth placement, Open3D ray casting.
labels
    Garment mask, visible key part and grasp points from the hit triangles.
look
    Colours, shading, shadows and the sensor model on the ray-cast scene.
scene
    One labelled sample (:func:`make_physics_sample`).
dataset
    A resumable dataset folder (:func:`generate_physics_dataset`).
"""

from .scene import PhysicsConfig, make_physics_sample
from .sim import require_mujoco

__all__ = ["PhysicsConfig", "make_physics_sample", "require_mujoco"]
