"""The ``clothgrasp`` command: ``synth``, ``train``, ``detect``, ``evaluate``, ``bench``, ``annotate``.

Each verb lives in ``clothgrasp_ros.commands.<verb>`` with ``register(sub)``
(adds its arguments to an argparse sub-parser) and ``run(args) -> int``.
Bad input ends in one line on stderr naming the file and the reason and exit
status 2, never a traceback (``docs/design.md``, "Command line").
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

VERBS = {
    "synth": "make a labelled synthetic dataset",
    "train": "fit the key-part model from a labelled dataset",
    "detect": "find the key part and the grasp points in PCD files",
    "evaluate": "the paper's Tables 1-3 on a labelled dataset",
    "bench": "per-stage timings of the pipeline",
    "annotate": "label frames (mask, class, key part, grasp points) in a local web page",
}

EXIT_OK = 0
EXIT_USAGE = 2


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit status 2."""


def _load(verb):
    try:
        return importlib.import_module(f"clothgrasp_ros.commands.{verb}")
    except ModuleNotFoundError as exc:
        if exc.name == f"clothgrasp_ros.commands.{verb}":
            return None
        raise


def build_parser(only=None) -> argparse.ArgumentParser:
    """The ``clothgrasp`` parser; ``only``: the one verb whose module is imported and whose
    arguments are registered ("": none; None: every verb), so ``clothgrasp --help`` and one
    verb's run do not import the others (the pipeline loads numba and OpenCV)."""
    parser = argparse.ArgumentParser(
        prog="clothgrasp",
        description="Grasp points to unfold a garment seen by an overhead RGB-D camera.",
    )

    parser.add_argument("--version", action="version", version=f"clothgrasp_ros {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True
    for verb, help_text in VERBS.items():
        p = sub.add_parser(verb, help=help_text, description=help_text)
        if only is not None and verb != only:
            continue
        module = _load(verb)
        if module is not None:
            module.register(p)
        p.set_defaults(_module=module)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    verb = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(only=verb if verb in VERBS else "")
    args = parser.parse_args(argv)
    module = args._module
    if module is None:
        print(f"clothgrasp {args.verb}: not implemented yet", file=sys.stderr)
        return EXIT_USAGE
    try:
        return int(module.run(args) or 0)
    except (CommandError, ValueError, TypeError, OSError) as exc:
        print(f"clothgrasp {args.verb}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"clothgrasp {args.verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
