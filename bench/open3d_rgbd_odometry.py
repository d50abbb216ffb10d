#!/usr/bin/python3
"""Open3D's RGB-D odometry on a TUM-layout sequence: the baseline of issue 5's 7-Scenes target.

Frame-to-frame open3d.pipelines.odometry.compute_rgbd_odometry (hybrid photometric + depth
Jacobian, Open3D's default), chained into camera poses, written in TUM format. Frames are the
lines of associations.txt, every --every-th one, as `exosense odometry --every` takes them.

  bench/open3d_rgbd_odometry.py DATASET OUT.txt [--every 2] [--depth-factor 1000] [--json]

Prints (or with --json writes as JSON) the frame count, failures, and the time spent in
compute_rgbd_odometry alone (the processing, as exosense's track_s + estimate_s) and in total.
Needs Debian's python3-open3d (scripts/setup.sh installs it); run with /usr/bin/python3.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import open3d as o3d


def read_intrinsics(root, width, height):
    path = os.path.join(root, "camera-intrinsics.txt")
    if os.path.exists(path):
        k = np.loadtxt(path)
        return o3d.camera.PinholeCameraIntrinsic(width, height, k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    # TUM's default, as exosense's reader (pipeline/dataset/sequence.h).
    return o3d.camera.PinholeCameraIntrinsic(width, height, 525.0, 525.0, 319.5, 239.5)


def quaternion_xyzw(r):
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    trace = np.trace(r)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k])
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset")
    parser.add_argument("out")
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--depth-factor", type=float, default=5000.0)
    parser.add_argument("--depth-max", type=float, default=4.0, help="[m], Open3D's option")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.every < 1 or args.depth_factor <= 0:
        sys.exit("open3d_rgbd_odometry: --every must be >= 1 and --depth-factor > 0")

    with open(os.path.join(args.dataset, "associations.txt")) as f:
        rows = [line.split() for line in f if line.strip() and not line.startswith("#")]
    rows = rows[:: args.every]
    if len(rows) < 2:
        sys.exit("open3d_rgbd_odometry: fewer than 2 frames")

    def load(row):
        color = o3d.io.read_image(os.path.join(args.dataset, row[1]))
        depth = o3d.io.read_image(os.path.join(args.dataset, row[3]))
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            color, depth, depth_scale=args.depth_factor, depth_trunc=args.depth_max,
            convert_rgb_to_intensity=True)

    start = time.perf_counter()
    previous = load(rows[0])
    width, height = np.asarray(previous.depth).shape[1], np.asarray(previous.depth).shape[0]
    intrinsic = read_intrinsics(args.dataset, width, height)
    option = o3d.pipelines.odometry.OdometryOption()
    option.depth_max = args.depth_max
    jacobian = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
    T_world_camera = np.eye(4)
    poses = [(float(rows[0][0]), T_world_camera.copy())]
    failures = 0
    compute_s = 0.0
    for k, row in enumerate(rows[1:], 1):
        current = load(row)
        t0 = time.perf_counter()
        # The transform that maps the previous frame's points into the current frame.
        ok, T_cur_prev, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            previous, current, intrinsic, np.eye(4), jacobian, option)
        compute_s += time.perf_counter() - t0
        if ok:
            T_world_camera = T_world_camera @ np.linalg.inv(T_cur_prev)
        else:
            failures += 1  # Keep the last pose: Open3D reports no motion estimate.
        poses.append((float(row[0]), T_world_camera.copy()))
        previous = current
        if not args.json and k % 100 == 0:
            print(f"open3d: {k}/{len(rows) - 1} pairs", file=sys.stderr)
    total_s = time.perf_counter() - start

    with open(args.out, "w") as f:
        f.write("# timestamp tx ty tz qx qy qz qw (Open3D RGB-D odometry, camera poses)\n")
        for t, T in poses:
            q = quaternion_xyzw(T[:3, :3])
            f.write("%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n" % (t, *T[:3, 3], *q))
    duration = float(rows[-1][0]) - float(rows[0][0])
    report = {"frames": len(rows), "failures": failures, "compute_s": compute_s,
              "total_s": total_s, "sequence_s": duration,
              "processing_realtime_factor": duration / compute_s if compute_s > 0 else 0.0,
              "open3d": o3d.__version__}
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(report)


if __name__ == "__main__":
    main()
