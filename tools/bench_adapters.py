#!/usr/bin/env python3
"""Print the PointCloud2 <-> OrganizedCloud conversion times (median ms each way).

Usage: python tools/bench_adapters.py [--repeat N] [--pcd FILE]
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from msg_adapters.benchmark import bench_pointcloud2  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=50)
    parser.add_argument("--pcd", help="time this PCD file instead of a synthetic 640x480 cloud")
    args = parser.parse_args(argv)
    cloud = None
    if args.pcd:
        from clothgrasp_ros.io.pcd import read_pcd

        cloud = read_pcd(args.pcd)
    r = bench_pointcloud2(cloud, repeat=args.repeat)
    h, w = r["shape"]
    print(f"{w}x{h} x/y/z/rgb, {r['repeat']} runs each:")
    print(
        f"  OrganizedCloud -> PointCloud2: median {r['to_msg_ms']['median']:.2f} ms (min {r['to_msg_ms']['min']:.2f})"
    )
    print(
        f"  PointCloud2 -> OrganizedCloud: median {r['from_msg_ms']['median']:.2f} ms "
        f"(min {r['from_msg_ms']['min']:.2f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
