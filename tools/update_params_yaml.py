"""Rewrite the ``/**`` detector section of config/clothgrasp.yaml from GraspDetectorConfig.

    python tools/update_params_yaml.py [config/clothgrasp.yaml]

Keeps the rest of the file.  test/test_nodes.py checks that the file's values
equal GraspDetectorConfig's defaults, so run this after changing a default.
"""

import dataclasses
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from clothgrasp_ros.nodes.params import NODE_STAGES  # noqa: E402
from clothgrasp_ros.perception.config import GraspDetectorConfig  # noqa: E402

TITLES = {
    "segmentation": "1. garment segmentation",
    "normals": "2. surface normals",
    "keypart": "3-7. key-part detector (paper: stages 3-7 below) and its model",
    "entropy": "3. orientation entropy (64 x 64 bins in the paper)",
    "candidates": "4. key-part candidates (entropy maxima)",
    "contour": "5. active contour around each candidate",
    "descriptor": "6. VFH descriptor of the region",
    "classifier": "7. k-NN classifier (k = 10 in the paper)",
    "vesselness": "8. multiscale Frangi vesselness of the depth image",
    "wrinkles": "9. wrinkle candidates (vesselness maxima)",
    "roughness": "10. roughness index",
    "grasp": "11. grasp selection (Algorithms 2 and 3)",
}


def _fmt(v):
    if isinstance(v, tuple):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '""' if v == "" else v
    return repr(v)


def detector_section() -> str:
    users = {}
    for node, stages in NODE_STAGES.items():
        for s in stages:
            users.setdefault(s, []).append(node)
    out, stage = [], None
    for f in dataclasses.fields(GraspDetectorConfig):
        m = f.metadata
        if m["stage"] != stage:
            stage = m["stage"]
            out.append(
                f"    # -- {TITLES.get(stage, stage)}: {', '.join(users.get(stage, ['(no node)']))}"
            )
        d = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        rng = f" [{m['low']} - {m['high']}]" if m.get("low") is not None else ""
        if m.get("choices"):
            rng = f" [one of: {', '.join(m['choices'])}]"
        out.append(f"    # {m['description']}{rng}")
        out.append(f"    {f.name}: {_fmt(d)}")
    return "\n".join(out) + "\n"


def main(path=None):
    path = pathlib.Path(path or ROOT / "config" / "clothgrasp.yaml")
    text = path.read_text()
    m = re.search(r"^/\*\*:\n  ros__parameters:\n(.*?)(?=^\S)", text, flags=re.S | re.M)
    if not m:
        raise SystemExit(f"{path}: no '/**:' section")
    body = detector_section()
    new = text[: m.start(1)] + body + "\n" + text[m.end(1) :].lstrip("\n")
    path.write_text(new)
    print(
        f"{path}: /** section rewritten ({len(dataclasses.fields(GraspDetectorConfig))} parameters)"
    )


if __name__ == "__main__":
    main(*sys.argv[1:])
