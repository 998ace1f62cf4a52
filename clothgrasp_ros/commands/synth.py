"""``clothgrasp synth``: make a labelled synthetic dataset, or preview one."""

from __future__ import annotations

import os
import sys

from ..io.dataset import iter_dataset
from ..synth.generator import SynthConfig, generate_dataset
from ..synth.physics import sim as physics_sim
from ..synth.physics.dataset import generate_physics_dataset
from ..synth.physics.scene import PhysicsConfig
from ..synth.preview import contact_sheet
from ..synth.relief import FOLD_LEVELS
from ._common import check_at_least

__all__ = ["register", "run"]


def register(parser) -> None:
    """Add the ``synth`` arguments to an argparse (sub-)parser."""
    parser.add_argument("--out", help="output folder of the new dataset")
    parser.add_argument("--count", type=int, default=30, help="number of samples (default 30)")
    parser.add_argument(
        "--seed", type=int, default=0, help="dataset seed (default 0); same seed, same bytes"
    )
    parser.add_argument(
        "--classes",
        default="shirt,tshirt,pants",
        help="comma-separated garment classes, taken round-robin (default all three)",
    )
    parser.add_argument(
        "--wrinkle",
        default="medium",
        choices=("low", "medium", "high"),
        help="how many wrinkles (default medium)",
    )
    parser.add_argument(
        "--folds",
        default="some",
        help="fold-overs: none, some, many, or a probability in [0, 1] (default some)",
    )
    parser.add_argument(
        "--textiles",
        type=float,
        default=0.15,
        metavar="FRACTION",
        help="share of the samples that are towels, napkins or blankets, class none "
        "(default 0.15)",
    )
    parser.add_argument(
        "--hidden",
        type=float,
        default=0.10,
        metavar="FRACTION",
        help="share of the samples that are garments with the key part hidden under a fold "
        "or out of view (default 0.10)",
    )
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument(
        "--engine",
        default="procedural",
        choices=("procedural", "physics"),
        help="procedural: height-field garments, fast (default); physics: MuJoCo cloth "
        "simulation, dropped, dragged or folded (needs the 'physics' extra; resumable: "
        "complete scenes already in --out are kept)",
    )
    parser.add_argument(
        "--spacing",
        type=float,
        default=0.04,
        metavar="METRES",
        help="physics: mesh edge length of the simulated cloth (default 0.04)",
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=1.2,
        metavar="SECONDS",
        help="physics: most simulated time after the cloth is let go; a scene stops "
        "earlier once it has settled (default 1.2)",
    )
    parser.add_argument(
        "--preview", metavar="PNG", help="write a contact sheet of the dataset to PNG"
    )
    parser.add_argument(
        "--dataset", help="with --preview and no --out: preview this existing folder"
    )
    parser.add_argument(
        "--preview-count", type=int, default=9, help="samples on the contact sheet (default 9)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _folds(value):

    if value in FOLD_LEVELS:
        return value
    try:
        p = float(value)
    except ValueError:
        raise ValueError(
            f"--folds must be none, some, many or a probability, got {value!r}"
        ) from None
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"--folds probability must be in [0, 1], got {value!r}")
    return p


def _physics(args):
    """``--engine physics``: the MuJoCo generator (:mod:`clothgrasp_ros.synth.physics`) and its
    config; ValueError naming the extra when MuJoCo is missing."""

    try:
        physics_sim.require_mujoco()
    except ImportError as exc:  # one line naming the extra, not a traceback
        raise ValueError(str(exc)) from None

    if not 0.008 <= args.spacing <= 0.1:
        raise ValueError(f"--spacing must be in [0.008, 0.1] metres, got {args.spacing}")
    if not 0.0 <= args.settle <= 10.0:
        raise ValueError(f"--settle must be in [0, 10] seconds, got {args.settle}")
    return generate_physics_dataset, PhysicsConfig(
        spacing=args.spacing, sim=physics_sim.SimSettings(duration=args.settle)
    )


def run(args) -> int:
    """Generate (``--out``) and/or preview (``--preview``); returns the exit status."""

    if not args.out and not (args.preview and args.dataset):
        raise ValueError("give --out DIR to generate, or --preview PNG --dataset DIR to preview")
    if args.out:
        check_at_least(args, count=1, jobs=1, seed=0)
        classes = [c.strip() for c in args.classes.split(",") if c.strip()]
        cfg = SynthConfig(wrinkle=args.wrinkle, folds=_folds(args.folds))
        if os.path.exists(args.out) and not os.path.isdir(args.out):
            raise ValueError(f"{args.out}: exists and is not a folder")
        for name in ("textiles", "hidden"):
            f = getattr(args, name)
            if not 0.0 <= f < 1.0:
                raise ValueError(f"--{name} must be a fraction in [0, 1), got {f}")
        if args.textiles + args.hidden >= 1.0:
            raise ValueError(
                f"--textiles + --hidden must be below 1, got {args.textiles} + {args.hidden}"
            )
        physics = getattr(args, "engine", "procedural") == "physics"
        generate, cfg = _physics(args) if physics else (generate_dataset, cfg)
        made = generate(
            args.out,
            args.count,
            args.seed,
            classes,
            cfg,
            jobs=args.jobs,
            progress=not args.quiet,
            textiles=args.textiles,
            hidden=args.hidden,
        )
        # the physics engine resumes: it returns (names, how many it made)
        written = made[1] if physics else args.count
        if physics and not args.quiet and written < args.count:
            print(
                f"kept {args.count - written} complete samples already in {args.out}",
                file=sys.stderr,
            )
        if not args.quiet:
            print(f"wrote {written} samples to {args.out}", file=sys.stderr)
    if args.preview:
        folder = args.dataset or args.out
        path = contact_sheet(
            iter_dataset(folder),
            args.preview,
            max_samples=args.preview_count,
            title=os.path.abspath(folder),
        )
        if not args.quiet:
            print(f"wrote {path}", file=sys.stderr)
    return 0
