"""Helper of tools/make_vfh_fixtures.sh: writes the input patches of the VFH golden fixtures.

Real patches: 60 x 60 px crops (every second pixel, NaN dropped) of three
frames of ../shared/realdata around a garment area.  Synthetic patches
(seeded): a noisy tilted plane, a sphere cap, a ridge, a cylinder piece,
1 m in front of the camera.  All are written as unorganized (HEIGHT 1) ASCII
PCD with x y z float32 (9 significant digits, so PCL parses the exact
floats), because pcl_normal_estimation would switch to integral-image
normals on an organized cloud.

Usage: python tools/vfh_fixture_patches.py REALDATA_DIR OUT_DIR
       python tools/vfh_fixture_patches.py --scale-normals IN.pcd OUT.pcd FACTOR
"""

import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# (file stem, centre row, centre col): garment areas, chosen from a coarse depth map.
REAL = [
    ("polo01_1_fold", 210, 280),
    ("s1_sweater01_1_fold", 210, 280),
    ("robe01_1_fold", 270, 360),
]
HALF = 30
STRIDE = 2


def write_ascii_pcd(path, columns, names):
    data = np.column_stack(columns).astype(np.float32)
    n = data.shape[0]
    k = len(names)
    head = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {' '.join(names)}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
        f"COUNT {' '.join(['1'] * k)}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
        f"POINTS {n}\nDATA ascii\n"
    )
    with open(path, "w") as f:
        f.write(head)
        for row in data:
            f.write(" ".join(f"{float(v):.9g}" for v in row) + "\n")


def read_ascii_pcd(path):
    """(names, (N, k) float32) of an ASCII PCD with COUNT 1 fields."""
    names = None
    with open(path) as f:
        lines = f.read().splitlines()
    for i, line in enumerate(lines):
        if line.startswith("FIELDS"):
            names = line.split()[1:]
        if line.startswith("DATA"):
            if line.split()[1] != "ascii":
                raise ValueError(f"{path}: not an ascii PCD")
            body = lines[i + 1 :]
            break
    arr = np.array(
        [[float(t) for t in row.split()] for row in body if row.strip()], dtype=np.float32
    )
    return names, arr.reshape(-1, len(names))


def synthetic(rng):
    out = {}
    # Tilted plane, 10 cm square, 1 mm noise along z.
    u, v = rng.uniform(-0.05, 0.05, (2, 700))
    out["syn_plane"] = np.column_stack(
        [u, v, 1.0 + 0.3 * u + 0.1 * v + rng.normal(0, 0.001, u.size)]
    )
    # Sphere cap, radius 6 cm, facing the camera.
    th = rng.uniform(0, 2 * np.pi, 800)
    ph = np.arccos(rng.uniform(np.cos(0.8), 1.0, 800))
    r = 0.06
    out["syn_sphere_cap"] = np.column_stack(
        [r * np.sin(ph) * np.cos(th), r * np.sin(ph) * np.sin(th), 1.0 - r * np.cos(ph)]
    )
    # Ridge (a wrinkle): Gaussian bump along y, 1.5 cm high.
    u, v = rng.uniform(-0.05, 0.05, (2, 800))
    out["syn_ridge"] = np.column_stack(
        [u, v, 1.0 - 0.015 * np.exp(-(u**2) / (2 * 0.01**2)) + rng.normal(0, 0.0005, u.size)]
    )
    # Cylinder piece, radius 4 cm, axis along y, 120 degrees facing the camera.
    a = rng.uniform(-np.pi / 3, np.pi / 3, 700)
    y = rng.uniform(-0.05, 0.05, 700)
    out["syn_cylinder"] = np.column_stack([0.04 * np.sin(a), y, 1.0 - 0.04 * np.cos(a)])
    return out


def main(argv):
    if argv and argv[0] == "--scale-normals":
        names, arr = read_ascii_pcd(argv[1])
        for nm in ("normal_x", "normal_y", "normal_z"):
            arr[:, names.index(nm)] *= np.float32(argv[3])
        write_ascii_pcd(argv[2], [arr[:, i] for i in range(arr.shape[1])], names)
        return 0
    realdir, outdir = pathlib.Path(argv[0]), pathlib.Path(argv[1])
    outdir.mkdir(parents=True, exist_ok=True)
    from clothgrasp_ros.io.pcd import read_pcd

    for stem, r, c in REAL:
        xyz = read_pcd(realdir / f"{stem}.pcd").xyz
        crop = xyz[r - HALF : r + HALF : STRIDE, c - HALF : c + HALF : STRIDE].reshape(-1, 3)
        crop = crop[np.all(np.isfinite(crop), axis=1)]
        write_ascii_pcd(
            outdir / f"real_{stem}.pcd", [crop[:, 0], crop[:, 1], crop[:, 2]], ["x", "y", "z"]
        )
    for name, pts in synthetic(np.random.default_rng(20260613)).items():
        write_ascii_pcd(outdir / f"{name}.pcd", [pts[:, 0], pts[:, 1], pts[:, 2]], ["x", "y", "z"])
    # Two points with hand-set normals (the smallest input PCL accepts).
    write_ascii_pcd(
        outdir / "tiny_two_points_ne.pcd",
        [[0.0, 0.01], [0.0, 0.0], [1.0, 1.0], [0.0, 0.6], [0.0, 0.0], [-1.0, -0.8], [0.0, 0.0]],
        ["x", "y", "z", "normal_x", "normal_y", "normal_z", "curvature"],
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
