#!/usr/bin/env bash
# Golden fixtures of test/test_vfh.py, test_voxel.py, test_patch_normals.py, made with the
# PCL 1.13 command-line tools of Debian (pcl-tools 1.13.0+dfsg):
#   pcl_normal_estimation IN OUT -radius R      (NormalEstimation + KdTree: the input is unorganized)
#   pcl_normal_estimation IN OUT -k K
#   pcl_voxel_grid IN OUT -leaf L,L,L           (VoxelGrid<PCLPointCloud2>, field z, limits +-DBL_MAX)
#   pcl_vfh_estimation IN OUT                   (VFHEstimation defaults, reads the normals of IN)
#   pcl_convert_pcd_ascii_binary IN OUT 0       (binary / binary_compressed -> ascii)
# The VFH tool always runs on the ascii copy of the normals that the tests read, so both see
# exactly the same floats.
# Usage: tools/make_vfh_fixtures.sh [REALDATA_DIR] [OUT_DIR]
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
REAL="${1:-$HERE/../../shared/realdata}"
OUT="${2:-$HERE/../test/fixtures/vfh}"
PY="${PYTHON:-$(dirname "$0")/../.venv/bin/python}"
RADIUS=0.012      # normal radius, metres (~6 px at 1 m for the stride-2 real crops)
KNN=16            # k of the k-NN normal fixtures
LEAF=0.005        # voxel leaf, metres
mkdir -p "$OUT"
rm -f "$OUT"/*.pcd
TMP="$(mktemp -d)"; trap 'rm -rf "$TMP"' EXIT

ascii() { pcl_convert_pcd_ascii_binary "$1" "$2" 0 >/dev/null 2>&1; }
run() { echo "+ $*" >>"$OUT/COMMANDS.txt"; "$@" >/dev/null 2>&1; }

: >"$OUT/COMMANDS.txt"
echo "# made by tools/make_vfh_fixtures.sh with Debian PCL $(dpkg-query -W -f='${Version}' libpcl-features1.13 2>/dev/null) (radius $RADIUS, k $KNN, leaf $LEAF)" >>"$OUT/COMMANDS.txt"
"$PY" "$HERE/vfh_fixture_patches.py" "$REAL" "$OUT"
for f in "$OUT"/real_*.pcd "$OUT"/syn_*.pcd; do
  b="${f%.pcd}"; n="$(basename "$b")"
  # normals (radius) -> ascii -> VFH
  run pcl_normal_estimation "$f" "$TMP/$n.ne.pcd" -radius "$RADIUS"
  ascii "$TMP/$n.ne.pcd" "${b}_ne.pcd"
  run pcl_vfh_estimation "${b}_ne.pcd" "${b}_vfh.pcd"
  # the descriptor chain of the paper: voxel grid -> normals -> VFH
  run pcl_voxel_grid "$f" "$TMP/$n.vg.pcd" -leaf "$LEAF,$LEAF,$LEAF"
  ascii "$TMP/$n.vg.pcd" "${b}_vg.pcd"
  run pcl_normal_estimation "${b}_vg.pcd" "$TMP/$n.vgne.pcd" -radius "$RADIUS"
  ascii "$TMP/$n.vgne.pcd" "${b}_vg_ne.pcd"
  run pcl_vfh_estimation "${b}_vg_ne.pcd" "${b}_vg_vfh.pcd"
done
# k-NN normals on the real patches and the ridge only (keeps the fixtures small)
for n in real_polo01_1_fold real_s1_sweater01_1_fold real_robe01_1_fold syn_ridge; do
  f="$OUT/$n.pcd"; b="$OUT/$n"
  run pcl_normal_estimation "$f" "$TMP/$n.nek.pcd" -k "$KNN"
  ascii "$TMP/$n.nek.pcd" "${b}_nek.pcd"
done
# PCL does not normalise the normals: VFH of normals scaled by 1.5
"$PY" "$HERE/vfh_fixture_patches.py" --scale-normals "$OUT/syn_sphere_cap_ne.pcd" "$OUT/scaled_sphere_cap_ne.pcd" 1.5
run pcl_vfh_estimation "$OUT/scaled_sphere_cap_ne.pcd" "$OUT/scaled_sphere_cap_vfh.pcd"
run pcl_vfh_estimation "$OUT/tiny_two_points_ne.pcd" "$OUT/tiny_two_points_vfh.pcd"
sed -i "s#$TMP/##g; s#$OUT/##g; s#$HERE/../test/fixtures/vfh/##g" "$OUT/COMMANDS.txt"
du -ch "$OUT" | tail -1
