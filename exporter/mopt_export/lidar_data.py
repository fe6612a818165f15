"""SemanticKITTI-layout LiDAR scans: the spherical range projection the C++ runtime uses, 5-channel range
images and per-pixel labels (datasets.SemanticKittiDataset streams them for training), a toy scan generator,
and box statistics for the anchor choice.

Layout: ROOT/sequences/NN/{velodyne/NNNNNN.bin, labels/NNNNNN.label} (ROOT may also be one sequence folder, or a
folder of NN/ sequences). .bin: float32 (x, y, z, remission) per point; .label: uint32 per point, semantic =
label & 0xFFFF (raw SemanticKITTI id, mapped to the MOPT order of config.SEMANTICKITTI), instance = label >> 16
(0 for stuff, >= 1 for things, stable over the sequence; unique within a class only).

Projection (float64, exactly as the runtime): r = |p|, points with r == 0 are dropped; yaw = -atan2(y, x),
pitch = asin(z / r); u = 0.5 (yaw / pi + 1) W, v = (1 - (pitch - fov_down) / fov) H; col = clamp(floor(u)),
row = clamp(floor(v)). The closest point wins a pixel (smallest r; on equal r the larger point index).
Channels [r, x, y, z, remission] (float32), normalised with config.LIDAR_MEAN/LIDAR_STD, empty pixels 0.

    python3 -m mopt_export.lidar_data --stats ROOT   # box statistics and the anchors' coverage
"""
import argparse
import glob
import math
import os
import sys
from typing import List

import numpy as np
import torch

from .config import LIDAR_FOV_DOWN_DEG, LIDAR_FOV_UP_DEG, LIDAR_MEAN, LIDAR_STD, ExportError, ModelConfig

VOID = 255

# Raw SemanticKITTI id -> MOPT class (config.SEMANTICKITTI order: 11 stuff, then 8 things). Others: void.
RAW_TO_MOPT = {
    40: 0, 60: 0, 44: 1, 48: 2, 49: 3, 50: 4, 51: 5, 70: 6, 71: 7, 72: 8, 80: 9, 81: 10,
    10: 11, 252: 11, 11: 12, 15: 13, 18: 14, 258: 14, 13: 15, 16: 15, 20: 15, 256: 15, 257: 15, 259: 15,
    30: 16, 254: 16, 31: 17, 253: 17, 32: 18, 255: 18,
}
_LUT = np.full(1 << 16, VOID, dtype=np.uint8)
for _raw, _c in RAW_TO_MOPT.items():
    _LUT[_raw] = _c


def map_classes(raw_semantic: np.ndarray) -> np.ndarray:
    """Raw SemanticKITTI ids (label & 0xFFFF) -> MOPT class ids (uint8, 255 void)."""
    return _LUT[np.asarray(raw_semantic).astype(np.int64) & 0xFFFF]


# ---------------------------------------------------------------------------------------------------------
# Reading

def read_scan(path: str) -> np.ndarray:
    """[N, 4] float32 (x, y, z, remission)."""
    size = os.path.getsize(path)
    if size % 16 != 0:
        raise ExportError(f"'{path}': {size} bytes is not a multiple of 16 (float32 x, y, z, remission per point)")
    pts = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    bad = ~np.isfinite(pts).all(1)
    if bad.any():
        i = int(np.argmax(bad))
        raise ExportError(f"'{path}': point {i} has non-finite values {pts[i].tolist()} "
                          f"({int(bad.sum())} such points)")
    return pts


def read_labels(path: str, num_points: int) -> np.ndarray:
    """[N] uint32."""
    size = os.path.getsize(path)
    if size % 4 != 0:
        raise ExportError(f"'{path}': {size} bytes is not a multiple of 4 (uint32 per point)")
    lab = np.fromfile(path, dtype="<u4")
    if lab.shape[0] != num_points:
        raise ExportError(f"'{path}': {lab.shape[0]} labels for {num_points} points in the scan")
    return lab


# ---------------------------------------------------------------------------------------------------------
# Projection

def project(points: np.ndarray, h: int = 64, w: int = 2048, fov_up_deg: float = LIDAR_FOV_UP_DEG,
            fov_down_deg: float = LIDAR_FOV_DOWN_DEG):
    """Spherical projection. Returns (channels [5, H, W] float32 raw [r, x, y, z, remission], 0 on empty
    pixels; index [H, W] int64 of the winning point, -1 on empty pixels)."""
    p = np.asarray(points)
    x, y, z = (p[:, k].astype(np.float64) for k in range(3))
    r = np.sqrt(x * x + y * y + z * z)
    idx = np.nonzero(r > 0)[0]
    x, y, z, r = x[idx], y[idx], z[idx], r[idx]
    fov_up = fov_up_deg * math.pi / 180.0
    fov_down = fov_down_deg * math.pi / 180.0
    fov = fov_up - fov_down
    yaw = -np.arctan2(y, x)
    pitch = np.arcsin(z / r)
    u = 0.5 * (yaw / math.pi + 1.0) * w
    v = (1.0 - (pitch - fov_down) / fov) * h
    col = np.clip(np.floor(u), 0, w - 1).astype(np.int64)
    row = np.clip(np.floor(v), 0, h - 1).astype(np.int64)
    pix = row * w + col
    # Sorted by pixel, then by decreasing r, then by increasing index: the last of each pixel run wins.
    order = np.lexsort((idx, -r, pix))
    sp = pix[order]
    last = np.ones(sp.shape[0], dtype=bool)
    last[:-1] = sp[1:] != sp[:-1]
    win_pix, win = sp[last], order[last]
    index = np.full(h * w, -1, dtype=np.int64)
    index[win_pix] = idx[win]
    chans = np.zeros((5, h * w), dtype=np.float32)
    chans[0, win_pix] = r[win].astype(np.float32)
    chans[1:, win_pix] = p[idx[win], :4].astype(np.float32).T
    return chans.reshape(5, h, w), index.reshape(h, w)


def normalise_range(chans: np.ndarray, index: np.ndarray) -> np.ndarray:
    """(v - mean) / std per channel (float32), 0 on empty pixels (index -1)."""
    mean = np.asarray(LIDAR_MEAN, dtype=np.float32).reshape(5, 1, 1)
    std = np.asarray(LIDAR_STD, dtype=np.float32).reshape(5, 1, 1)
    out = (chans - mean) / std
    out[:, index < 0] = 0.0
    return out


def pixel_labels(labels: np.ndarray, index: np.ndarray):
    """Per pixel: MOPT class (uint8, 255 void / empty) and raw instance id (uint32, 0 none) of the winner."""
    valid = index >= 0
    sem = np.full(index.shape, VOID, dtype=np.uint8)
    ins = np.zeros(index.shape, dtype=np.uint32)
    lab = labels[index[valid]]
    sem[valid] = map_classes(lab & 0xFFFF)
    ins[valid] = lab >> 16
    return sem, ins


# ---------------------------------------------------------------------------------------------------------
# Sequences

def find_sequences(root: str) -> List[str]:
    """ROOT itself (has velodyne/), else ROOT/sequences/*/ or ROOT/*/ with velodyne/, in name order."""
    if os.path.isdir(os.path.join(root, "velodyne")):
        return [root]
    for pat in (os.path.join(root, "sequences", "*", "velodyne"), os.path.join(root, "*", "velodyne")):
        found = sorted(os.path.dirname(p) for p in glob.glob(pat))
        if found:
            return found
    raise ExportError(f"'{root}': no velodyne/ folder, sequences/NN/velodyne/ or NN/velodyne/ "
                      f"(SemanticKITTI layout)")



# ---------------------------------------------------------------------------------------------------------
# A toy generator (tests, timing): a ray-cast HDL-64-like scan of a ground plane, a round wall and moving boxes.

def toy_scan(frame: int, h: int = 64, w: int = 2048, objects=None, seed: int = 0):
    """Points [N, 4] float32 and labels [N] uint32: one ray per pixel centre, the nearest hit of the ground
    (z = -1.73, road 40 within 8 m of the x axis, else terrain 72), a building wall (50) at 40 m, and boxes
    (raw class, instance, centre x, y, vx, vy, size dx, dy, dz, moving with the frame)."""
    if objects is None:
        objects = [(10, 1, 8.0, -3.0, 0.5, 0.0, 4.2, 1.8, 1.5), (10, 2, 20.0, 4.0, -0.4, 0.0, 4.2, 1.8, 1.5),
                   (30, 1, 6.0, 3.0, 0.0, -0.1, 0.6, 0.6, 1.75), (18, 1, -15.0, -5.0, 0.3, 0.0, 9.0, 2.5, 3.0)]
    rng = np.random.default_rng(seed * 1000 + frame)
    fu, fd = math.radians(LIDAR_FOV_UP_DEG), math.radians(LIDAR_FOV_DOWN_DEG)
    rows, cols = np.meshgrid(np.arange(h) + 0.5, np.arange(w) + 0.5, indexing="ij")
    pitch = fd + (1.0 - rows / h) * (fu - fd)
    yaw = (2.0 * cols / w - 1.0) * math.pi
    d = np.stack([np.cos(pitch) * np.cos(-yaw), np.cos(pitch) * np.sin(-yaw), np.sin(pitch)], -1).reshape(-1, 3)
    n = d.shape[0]
    t = np.full(n, np.inf)
    lab = np.zeros(n, dtype=np.uint32)
    down = d[:, 2] < -1e-6
    tg = np.where(down, -1.73 / np.where(down, d[:, 2], -1.0), np.inf)
    hit = tg < t
    t[hit] = tg[hit]
    lab[hit] = 72
    road = hit & (np.abs(tg * d[:, 1]) < 8.0)
    lab[road] = 40
    dxy = np.hypot(d[:, 0], d[:, 1])
    tw = np.where(dxy > 1e-9, 40.0 / np.maximum(dxy, 1e-9), np.inf)
    hit = tw < t
    t[hit] = tw[hit]
    lab[hit] = 50
    for (cls, inst, cx, cy, vx, vy, sx, sy, sz) in objects:
        c = np.array([cx + vx * frame, cy + vy * frame, -1.73 + sz / 2])
        lo, hi = c - np.array([sx, sy, sz]) / 2, c + np.array([sx, sy, sz]) / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = lo / d, hi / d
        tmin = np.nanmax(np.minimum(t1, t2), 1)
        tmax = np.nanmin(np.maximum(t1, t2), 1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < t)
        t[hit] = tmin[hit]
        lab[hit] = cls | (inst << 16)
    keep = np.isfinite(t)
    t = t[keep] * (1.0 + 0.002 * rng.standard_normal(int(keep.sum())))
    pts = np.concatenate([d[keep] * t[:, None], rng.uniform(0.0, 0.6, (int(keep.sum()), 1))], 1)
    return pts.astype(np.float32), lab[keep]


def write_toy_sequences(root: str, sequences: int = 1, frames: int = 4, h: int = 64, w: int = 2048) -> str:
    """ROOT/sequences/NN/{velodyne,labels}/NNNNNN.{bin,label}. Returns ROOT."""
    for s in range(sequences):
        d = os.path.join(root, "sequences", f"{s:02d}")
        os.makedirs(os.path.join(d, "velodyne"), exist_ok=True)
        os.makedirs(os.path.join(d, "labels"), exist_ok=True)
        for f in range(frames):
            pts, lab = toy_scan(f, h, w, seed=s)
            pts.tofile(os.path.join(d, "velodyne", f"{f:06d}.bin"))
            lab.astype("<u4").tofile(os.path.join(d, "labels", f"{f:06d}.label"))
    return root


# ---------------------------------------------------------------------------------------------------------
# Box statistics (anchor choice)

def anchor_boxes(sizes, ratios):
    """torchvision's base anchors (ratio = h/w, size = sqrt(area)), centred at 0, rounded as it rounds them."""
    out = []
    for s in sizes:
        for r in ratios:
            hr = math.sqrt(r)
            ws, hs = s / hr, s * hr
            out.append([round(-ws / 2), round(-hs / 2), round(ws / 2), round(hs / 2)])
    return torch.tensor(out, dtype=torch.float32)


def best_anchor_iou(boxes: torch.Tensor, sizes, ratios) -> torch.Tensor:
    """Per box, the best IoU with a base anchor at the same centre (an upper bound of what the RPN sees)."""
    from torchvision.ops import box_iou
    if boxes.shape[0] == 0:
        return torch.zeros(0)
    c = (boxes[:, :2] + boxes[:, 2:]) / 2
    centred = torch.cat([boxes[:, :2] - c, boxes[:, 2:] - c], 1)
    return box_iou(centred, anchor_boxes(sizes, ratios)).max(1).values


def box_stats(dataset, class_names, anchors=(), limit=100000):
    """Text report over up to `limit` unaugmented scans of a SemanticKittiDataset: per thing class the box
    height, width, h/w and sqrt(area) percentiles, and for every (sizes, ratios) in `anchors` the best centred
    anchor IoU percentiles."""
    from .datasets import instance_targets
    per = {}
    for _, _, track in dataset.iter_frames(limit):
        t = instance_targets(track, dataset.num_stuff)
        for b, l in zip(t["boxes"], t["labels"].tolist()):
            per.setdefault(l, []).append(b)
    lines = []
    allb = []
    q = torch.tensor([0.05, 0.25, 0.5, 0.75, 0.95])
    for l in sorted(per):
        b = torch.stack(per[l])
        allb.append(b)
        wh = b[:, 2:] - b[:, :2]
        fmt = lambda v: "/".join(f"{x:.2f}" if x < 10 else f"{x:.0f}" for x in torch.quantile(v, q).tolist())
        lines.append(f"{class_names[l - 1]:>14} n={b.shape[0]:6d}  h {fmt(wh[:, 1])}  w {fmt(wh[:, 0])}  "
                     f"h/w {fmt(wh[:, 1] / wh[:, 0])}  sqrt(area) {fmt((wh[:, 0] * wh[:, 1]).sqrt())}")
    if allb:
        b = torch.cat(allb)
        for sizes, ratios in anchors:
            iou = best_anchor_iou(b, sizes, ratios)
            lines.append(f"anchors {tuple(sizes)} x {tuple(ratios)}: best IoU p5/p25/p50 "
                         + "/".join(f"{x:.2f}" for x in torch.quantile(iou, q[:3]).tolist())
                         + f", >= 0.5: {float((iou >= 0.5).float().mean()) * 100:.0f} %")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export.lidar_data", description=__doc__.split("\n")[0])
    p.add_argument("--stats", required=True, metavar="ROOT", help="SemanticKITTI-layout data")
    p.add_argument("--size", default="2048x64", help="range image WIDTHxHEIGHT (2048x64)")
    p.add_argument("--input", help=argparse.SUPPRESS)  # the old HxW spelling: refused with the new one
    a = p.parse_args(argv)
    from .config import parse_size, refuse_old_input
    try:
        refuse_old_input(a.input)
        h, w = parse_size(a.size)
        cfg = ModelConfig(arch="tiny", classes="semantickitti", input_h=h, input_w=w)
        from .datasets import SemanticKittiDataset
        scenes = SemanticKittiDataset(a.stats, cfg, t_w=1)
        names = [c.name for c in cfg.class_defs() if c.is_thing]
        from .config import ANCHOR_DEFAULTS
        cands = [ANCHOR_DEFAULTS["camera"], ANCHOR_DEFAULTS["lidar"],
                 ((16, 32, 64, 128), (0.25, 0.5, 1.0, 2.0))]
        print(box_stats(scenes, names, cands))
    except ExportError as e:
        print(f"mopt_export.lidar_data: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
