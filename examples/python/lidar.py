#!/usr/bin/python3
"""Panoptic tracking on LiDAR scans from Python: a SemanticKITTI sequence through the shipped LiDAR model,
per-scan tracks and the SemanticKITTI .label of each scan.

  examples/python/lidar.py graphs/models/ptn_tiny_semantickitti.mopt OUT_DIR SCAN.bin...
"""
import collections
import os
import sys

import numpy as np

import mopt


def main(argv):
    if len(argv) < 4:
        print(f"usage: {argv[0]} MODEL.mopt OUT_DIR SCAN.bin...", file=sys.stderr)
        return 2
    model = mopt.Model.load(argv[1])
    names = [c["name"] for c in model.classes]
    pipeline = mopt.Pipeline(model)
    os.makedirs(argv[2], exist_ok=True)
    for path in argv[3:]:
        # KITTI velodyne: float32 x, y, z, remission per point. Any N x 4 (or wider) float32 array works.
        points = np.fromfile(path, dtype=np.float32).reshape(-1, 4)
        frame = pipeline.step(points)
        tracks = collections.Counter(int(t) for t in frame.point_track[frame.point_track > 0])
        print(f"{os.path.basename(path)}: {len(points)} points, {len(tracks)} tracks")
        for track, count in sorted(tracks.items()):
            cls = int(np.bincount(frame.point_class[frame.point_track == track]).argmax())
            print(f"  track {track:3d} {names[cls]:12s} {count} points")
        out = os.path.join(argv[2], os.path.splitext(os.path.basename(path))[0] + ".label")
        frame.to_label(out)  # uint32 per point: raw SemanticKITTI id | track << 16
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv))
    except mopt.Error as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
