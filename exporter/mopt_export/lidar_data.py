"""SemanticKITTI-layout LiDAR sequences for training: the spherical range projection the C++ runtime uses,
5-channel range images, per-pixel semantic targets and per-instance targets, and a sampler of mini-sequences of
t_w scans with a random horizontal crop.

Layout: ROOT/sequences/NN/{velodyne/NNNNNN.bin, labels/NNNNNN.label} (ROOT may also be one sequence folder, or a
folder of NN/ sequences). .bin: float32 (x, y, z, remission) per point; .label: uint32 per point, semantic =
label & 0xFFFF (raw SemanticKITTI id, mapped to the MOPT order of config.SEMANTICKITTI), instance = label >> 16
(0 for stuff, >= 1 for things, stable over the sequence). poses.txt / calib.txt / times.txt are ignored.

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
import random
import sys
from typing import Dict, List, Optional, Tuple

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


def instances(sem: torch.Tensor, ins: torch.Tensor, ins_class: torch.Tensor, num_stuff: int):
    """Instance targets (data.py's form) of a frame: `ins` [H, W] compact ids (0 none, k >= 1 -> track ID k - 1,
    class ins_class[k]). Boxes x1, y1, x2, y2 in pixels (max + 1), labels 1..N_thing, masks uint8 [K, H, W]."""
    tracks, labels, boxes, masks = [], [], [], []
    for v in torch.unique(ins).tolist():
        if v == 0:
            continue
        m = ins == v
        ys, xs = torch.where(m)
        tracks.append(v - 1)
        labels.append(int(ins_class[v]) - num_stuff + 1)
        boxes.append([xs.min().item(), ys.min().item(), xs.max().item() + 1.0, ys.max().item() + 1.0])
        masks.append(m)
    h, w = ins.shape
    return dict(track_ids=torch.tensor(tracks, dtype=torch.int64),
                labels=torch.tensor(labels, dtype=torch.int64),
                boxes=torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4),
                masks=torch.stack(masks).to(torch.uint8) if masks else torch.zeros((0, h, w), dtype=torch.uint8))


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


class LidarScene:
    """One sequence in memory: normalised range images [N, 5, H, W] float16, semantic [N, H, W] uint8 (255 void),
    compact instance ids [N, H, W] int16 (0 none; id k -> track ID k - 1 and class ins_class[k], one id per
    (class, instance) of the sequence). ~1.6 MB a scan at 64x2048."""

    def __init__(self, root: str, cfg: ModelConfig):
        self.root = root
        scans = sorted(glob.glob(os.path.join(root, "velodyne", "*.bin")))
        if not scans:
            raise ExportError(f"'{root}': no velodyne/*.bin scans")
        h, w = cfg.input_h, cfg.input_w
        n = len(scans)
        self.names = []
        self.inputs = torch.zeros((n, 5, h, w), dtype=torch.float16)
        self.semantic = torch.zeros((n, h, w), dtype=torch.uint8)
        self.instance = torch.zeros((n, h, w), dtype=torch.int16)
        keys: Dict[Tuple[int, int], int] = {}
        classes = [0]
        num_stuff = cfg.num_stuff
        for i, path in enumerate(scans):
            stem = os.path.splitext(os.path.basename(path))[0]
            lpath = os.path.join(root, "labels", stem + ".label")
            if not os.path.isfile(lpath):
                raise ExportError(f"'{lpath}': missing (needed for scan '{path}')")
            pts = read_scan(path)
            lab = read_labels(lpath, pts.shape[0])
            chans, index = project(pts, h, w)
            sem, raw_ins = pixel_labels(lab, index)
            comp = np.zeros((h, w), dtype=np.int16)
            thing = (sem != VOID) & (sem >= num_stuff) & (raw_ins >= 1)
            if thing.any():
                pairs = np.stack([sem[thing].astype(np.int64), raw_ins[thing].astype(np.int64)], 1)
                uniq, inv = np.unique(pairs, axis=0, return_inverse=True)
                ids = np.empty(len(uniq), dtype=np.int64)
                for k, (c, v) in enumerate(uniq.tolist()):
                    key = (c, v)
                    if key not in keys:
                        keys[key] = len(classes)
                        classes.append(c)
                        if len(classes) > 32767:
                            raise ExportError(f"'{root}': more than 32766 thing instances in one sequence")
                    ids[k] = keys[key]
                comp[thing] = ids[inv.reshape(-1)]
            self.names.append(stem)
            self.inputs[i] = torch.from_numpy(normalise_range(chans, index).astype(np.float16))
            self.semantic[i] = torch.from_numpy(sem)
            self.instance[i] = torch.from_numpy(comp)
        self.ins_class = torch.tensor(classes, dtype=torch.int64)
        self.num_stuff = num_stuff

    def __len__(self):
        return self.inputs.shape[0]

    def targets(self, i: int, x0: int = 0, cw: Optional[int] = None):
        """Semantic [H, cw] (uint8) and instance targets of scan i cropped to columns x0 .. x0 + cw."""
        cw = self.inputs.shape[-1] - x0 if cw is None else cw
        sem = self.semantic[i, :, x0:x0 + cw]
        ins = self.instance[i, :, x0:x0 + cw].long()
        return sem, instances(sem, ins, self.ins_class, self.num_stuff)


def load_lidar_scenes(root: str, cfg: ModelConfig) -> List[LidarScene]:
    return [LidarScene(p, cfg) for p in find_sequences(root)]


def make_lidar_batch(scene: LidarScene, start: int, t_w: int, x0: int = 0, crop_w: Optional[int] = None):
    """t_w consecutive scans, all cropped to the same columns x0 .. x0 + crop_w (None: the full width):
    inputs [t_w, 5, H_pad, W_pad] float32 (zero padding bottom/right to /32), semantic [t_w, H, crop_w] int64,
    per-scan instance targets (instances cut by the crop are clipped, those left without pixels dropped)."""
    w = scene.inputs.shape[-1]
    cw = w - x0 if crop_w is None else crop_w
    if x0 < 0 or x0 + cw > w:
        raise ExportError(f"crop {x0}..{x0 + cw} outside the {w} columns of '{scene.root}'")
    imgs, sems, targets = [], [], []
    for i in range(start, start + t_w):
        x = scene.inputs[i, :, :, x0:x0 + cw].float()
        h = x.shape[1]
        imgs.append(torch.nn.functional.pad(x, [0, (cw + 31) // 32 * 32 - cw, 0, (h + 31) // 32 * 32 - h]))
        sem, t = scene.targets(i, x0, cw)
        sems.append(sem.long())
        targets.append(t)
    return torch.stack(imgs), torch.stack(sems), targets


class LidarSampler:
    """Seeded mini-sequences: a scene, a start scan and a crop column offset shared by the t_w scans. No flip
    (a mirror would have to negate the y channel). Its random.Random is checkpointed like data.py's sampler."""

    def __init__(self, scenes: List[LidarScene], t_w: int, seed: int, crop_w: int = 0):
        usable = [s for s in scenes if len(s) >= t_w]
        if not usable:
            raise ExportError(f"no sequence has at least t_w = {t_w} scans")
        w = usable[0].inputs.shape[-1]
        if crop_w < 0 or crop_w > w:
            raise ExportError(f"--crop-w {crop_w}: expected 0 (none) .. {w}")
        self.scenes, self.t_w, self.width = usable, t_w, w
        self.crop_w = crop_w if crop_w else w
        self.rng = random.Random(seed)

    def next(self):
        s = self.rng.choice(self.scenes)
        start = self.rng.randrange(0, len(s) - self.t_w + 1)
        x0 = self.rng.randrange(0, self.width - self.crop_w + 1)
        return s, start, x0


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


def box_stats(scenes: List[LidarScene], class_names, anchors=()):
    """Text report: per thing class the box height, width, h/w and sqrt(area) percentiles, and for every
    (sizes, ratios) in `anchors` the best centred anchor IoU percentiles."""
    per = {}
    for s in scenes:
        for i in range(len(s)):
            _, t = s.targets(i)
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
        scenes = load_lidar_scenes(a.stats, cfg)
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
