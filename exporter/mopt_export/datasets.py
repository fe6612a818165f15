"""Streaming training datasets: one `torch.utils.data.Dataset` per layout that reads the t_w frames of a
mini-sequence from disk when asked, augments them with one set of parameters for all its frames, and returns
the model's inputs and targets. A dataset object holds folder names and frame numbers only (a few bytes a
frame), so its memory does not grow with the data; DataLoader workers each read their own samples.

Layouts (`open_dataset` picks one from the folder, or `layout=`):
* Virtual KITTI 2 (`vkitti2`) as it ships, or as `mopt synth` writes it: <scene>/<variation>/frames/
  {rgb,classSegmentation,instanceSegmentation}/Camera_N/{rgb,classgt,instancegt}_%05d.*, and the textgt tables
  (colors.txt: class colours by name; info.txt: "trackID label model color", the class of every track). The
  tarballs may be extracted into one tree or side by side (ROOT/vkitti_2.0.3_rgb/, ROOT/vkitti_2.0.3_textgt/,
  ...); the text files may sit in <variation>/ or <variation>/textgt/. Instance PNG value v >= 1 is track v - 1
  (8-bit palette, grey or 16-bit); its class is info.txt's label.
* SemanticKITTI (`semantickitti`): ROOT/sequences/NN/{velodyne/*.bin, labels/*.label, poses.txt, calib.txt}
  (or one sequence, or NN/ folders). Scans are projected as the runtime does (lidar_data.project); raw ids go
  through lidar_data.RAW_TO_MOPT (SemanticKITTI's learning map with the moving classes on their static ones).
  An instance is a (class, instance id) pair, since the real labels reuse ids across classes; thing points with
  instance 0 keep their class but belong to no instance. poses.txt/calib.txt, when present, give each scan's
  pose in the velodyne frame (inv(Tr) P Tr), returned with the sample (the losses do not use it).
* KITTI-STEP (`kitti-step`, `--classes cityscapes`): ROOT/panoptic_maps/<split>/<seq>/<frame>.png with
  R = semantic id (Cityscapes train ids 0..18, 255 void) and G * 256 + B = instance id (person 11 and car 13 are
  tracked); images in ROOT/images/<split>/<seq>/ (DeepLab2's layout) or ROOT/training/image_02/<seq>/ (KITTI
  tracking's). An instance is a (class, instance id) pair.
* Cityscapes-VPS (`cityscapes-vps`, `--classes cityscapes`): ROOT (or ROOT/cityscapes_vps) with
  <split>/img/<video>_<frame>_<city>_<seq>_<n>_leftImg8bit.png, <split>/panoptic_video/<same stem>_gtFine_color.png
  (RGB: segment id R + 256 G + 65536 B, 0 void) and panoptic_gt_<split>_city_vps.json (COCO panoptic,
  category_id = Cityscapes train id). A sequence is a video, its frames the labelled ones (every 5th); a segment
  id is one object over its video. Crowd segments and stuff keep their class without an instance; ids the file's
  segments_info lacks are void. Instance = rank of the segment id among the video's thing segments + 1.

Every frame becomes (image, semantic [H, W] uint8 with 255 void, track [H, W] int64); a track key is
class << 16 | instance, so it is unique across classes and carries its class. Augmentation (camera): one scale
factor s (uniform in --scale-jitter), one crop of the training size (--size) at a random offset of the scaled
frame (void where the frame is smaller), one horizontal flip and one photometric change (gain, tint, offset)
for all frames of the mini-sequence. LiDAR: one column crop (--crop-w), no flip (a mirror would have to negate
y), no scaling (the projection fixes the geometry). Instances are then the pixels of each track key in the
augmented frame (boxes = their extent); those left without pixels are dropped.

Randomness: sample (epoch, index) draws its parameters from random.Random(sample_seed(seed, epoch, index)), so
a sample is the same whatever process, worker or rank reads it (what makes data parallel and resumed runs match
single-process ones).
"""
import bisect
import glob
import hashlib
import json
import os
import random
import re
from typing import List, Optional, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import Dataset, DistributedSampler, Sampler

from .config import ExportError, ModelConfig
from . import lidar_data as L

VOID = 255
TRACK_SHIFT = 16  # track key = class << 16 | instance id
T_W = 3
_NUM_RE = re.compile(r"(\d+)$")


def sample_seed(seed: int, epoch: int, index: int) -> int:
    """A 63-bit seed for one sample, independent of who reads it."""
    h = hashlib.blake2b(f"{seed}:{epoch}:{index}".encode(), digest_size=8).digest()
    return int.from_bytes(h, "little") >> 1


def read_rgb(path: str) -> torch.Tensor:
    from torchvision.io import ImageReadMode, read_image
    try:
        img = read_image(path, ImageReadMode.RGB)
    except RuntimeError as e:
        raise ExportError(f"'{path}': cannot read: {e}") from None
    return img


def read_index_png(path: str) -> np.ndarray:
    """A single-channel PNG's values: palette indices (the real VKITTI2), grey 8-bit or 16-bit."""
    from PIL import Image
    try:
        with Image.open(path) as im:
            if im.mode not in ("P", "L", "I;16", "I;16B", "I"):
                raise ExportError(f"'{path}': expected a single-channel (palette, grey or 16-bit) PNG, got "
                                  f"mode {im.mode}")
            return np.array(im).astype(np.int64)
    except (OSError, ValueError) as e:
        raise ExportError(f"'{path}': cannot read: {e}") from None


def _frame_numbers(folder: str, pattern: str, what: str) -> Tuple[np.ndarray, str]:
    """Sorted frame numbers of the files `pattern` (a glob with one *) in folder, and their extension."""
    files = glob.glob(os.path.join(folder, pattern))
    nums, exts = [], set()
    for f in files:
        stem, ext = os.path.splitext(os.path.basename(f))
        m = _NUM_RE.search(stem)
        if not m:
            raise ExportError(f"'{f}': no frame number in the file name")
        nums.append(int(m.group(1)))
        exts.add(ext)
    if not nums:
        raise ExportError(f"'{folder}': no {what} ({pattern})")
    if len(exts) > 1:
        raise ExportError(f"'{folder}': {what} with mixed extensions {sorted(exts)}")
    return np.array(sorted(nums), dtype=np.int32), exts.pop()


# -------------------------------------------------------------------------------------------------------------
# Targets and augmentation

def instance_targets(track: torch.Tensor, num_stuff: int):
    """Per track key (> 0, thing class) of a frame: track ID = the key, label = class - num_stuff + 1
    (torchvision's 1..N_thing), box x1, y1, x2, y2 = the pixels' extent (max + 1), mask uint8."""
    tracks, labels, boxes, masks = [], [], [], []
    for v in torch.unique(track).tolist():
        if v <= 0 or (v >> TRACK_SHIFT) < num_stuff:
            continue
        m = track == v
        ys, xs = torch.where(m)
        tracks.append(v)
        labels.append((v >> TRACK_SHIFT) - num_stuff + 1)
        boxes.append([xs.min().item(), ys.min().item(), xs.max().item() + 1.0, ys.max().item() + 1.0])
        masks.append(m)
    h, w = track.shape
    return dict(track_ids=torch.tensor(tracks, dtype=torch.int64),
                labels=torch.tensor(labels, dtype=torch.int64),
                boxes=torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4),
                masks=torch.stack(masks).to(torch.uint8) if masks else torch.zeros((0, h, w), dtype=torch.uint8))


def _nearest(x: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """Nearest-neighbour resize of the last two dims (any dtype: labels stay labels)."""
    sh, sw = x.shape[-2:]
    rows = ((torch.arange(h, dtype=torch.float64) + 0.5) * sh / h).long().clamp(max=sh - 1)
    cols = ((torch.arange(w, dtype=torch.float64) + 0.5) * sw / w).long().clamp(max=sw - 1)
    return x[..., rows, :][..., cols]


def _crop(x: torch.Tensor, y0: int, x0: int, h: int, w: int, fill) -> torch.Tensor:
    """x[..., y0:y0+h, x0:x0+w], filled with `fill` where that window leaves x."""
    out = torch.full(x.shape[:-2] + (h, w), fill, dtype=x.dtype)
    sh, sw = x.shape[-2:]
    hh, ww = min(h, sh - y0), min(w, sw - x0)
    out[..., :hh, :ww] = x[..., y0:y0 + hh, x0:x0 + ww]
    return out


def pad32(x: torch.Tensor) -> torch.Tensor:
    h, w = x.shape[-2:]
    return F.pad(x, [0, (w + 31) // 32 * 32 - w, 0, (h + 31) // 32 * 32 - h])


class SequenceDataset(Dataset):
    """Mini-sequences of t_w consecutive frames over a list of sequences. Index i is a window (sequence, start);
    a key is i or (epoch, i). Subclasses give `read_frame(seq, frame_number)` and `sequence_name(seq)`."""

    modality = "camera"

    def __init__(self, sequences: list, cfg: ModelConfig, seed: int = 0, scale=(1.0, 1.0), flip: bool = True,
                 photometric: float = 0.0, crop_w: int = 0, t_w: int = T_W):
        usable = [s for s in sequences if len(s["frames"]) >= t_w]
        if not usable:
            raise ExportError(f"no sequence has at least t_w = {t_w} frames")
        self.sequences = usable
        self.t_w = t_w
        self.size = (cfg.input_h, cfg.input_w)
        self.num_stuff = cfg.num_stuff
        self.mean, self.std = cfg.mean_std()
        self.seed = seed
        self.scale = (float(scale[0]), float(scale[1]))
        if not 0 < self.scale[0] <= self.scale[1]:
            raise ExportError(f"--scale-jitter {scale}: expected 0 < low <= high")
        self.flip = flip
        self.photometric = photometric
        self.crop_w = crop_w
        counts = [len(s["frames"]) - t_w + 1 for s in usable]
        self.offsets = np.cumsum([0] + counts).astype(np.int64)

    def __len__(self):
        return int(self.offsets[-1])

    def window(self, index: int) -> Tuple[int, int]:
        if not 0 <= index < len(self):
            raise IndexError(index)
        s = bisect.bisect_right(self.offsets, index) - 1
        return s, int(index - self.offsets[s])

    def calibration_windows(self, limit: int) -> List[Tuple[int, int]]:
        """Deterministic (sequence, start) windows: first, middle and last t_w frames of every sequence."""
        out = []
        for s, seq in enumerate(self.sequences):
            n = len(seq["frames"])
            for st in (0, (n - self.t_w) // 2, n - self.t_w):
                out.append((s, st))
        return out[:limit]

    def __getitem__(self, key):
        epoch, index = key if isinstance(key, tuple) else (0, key)
        s, start = self.window(int(index))
        seed = sample_seed(self.seed, int(epoch), int(index))
        sample = self.make_sample(s, start, random.Random(seed))
        sample.update(seed=seed, index=int(index), epoch=int(epoch))
        return sample

    def make_sample(self, s: int, start: int, rng: Optional[random.Random], aug: Optional[dict] = None):
        """The mini-sequence of sequence s from `start`, augmented with parameters drawn from rng (None: no
        augmentation), or with `aug` (draw()'s dict) when given."""
        seq = self.sequences[s]
        frames = [self.read_frame(seq, int(seq["frames"][start + k])) for k in range(self.t_w)]
        shapes = {tuple(f[0].shape[-2:]) for f in frames}
        if len(shapes) > 1:
            raise ExportError(f"'{self.sequence_name(seq)}': frames {start}..{start + self.t_w - 1} differ in "
                              f"size {sorted(shapes)}")
        aug = self.draw(rng, shapes.pop()) if aug is None else aug
        imgs, sems, targets = [], [], []
        for img, sem, track in frames:
            x, sem, track = self.apply(aug, img, sem, track)
            imgs.append(pad32(x))
            sems.append(sem.long())
            targets.append(instance_targets(track, self.num_stuff))
        return dict(images=torch.stack(imgs), semantic=torch.stack(sems), targets=targets,
                    sequence=self.sequence_name(seq), start=start, aug=aug)

    # -- camera augmentation (LidarDataset overrides draw/apply)
    def draw(self, rng, frame_hw):
        h, w = self.size
        fh, fw = frame_hw
        if rng is None:
            return dict(scale=1.0, y0=0, x0=0, flip=False, photo=None)
        lo, hi = self.scale
        s = lo if lo == hi else rng.uniform(lo, hi)
        sh, sw = max(1, int(round(fh * s))), max(1, int(round(fw * s)))
        y0 = rng.randrange(0, max(0, sh - h) + 1)
        x0 = rng.randrange(0, max(0, sw - w) + 1)
        flip = self.flip and rng.random() < 0.5
        photo = None
        if self.photometric:
            p = self.photometric
            g = 1.0 + p * (2 * rng.random() - 1)
            photo = ([g * (1.0 + 0.5 * p * (2 * rng.random() - 1)) for _ in range(3)],
                     40.0 * p * (2 * rng.random() - 1))
        return dict(scale=s, y0=y0, x0=x0, flip=flip, photo=photo)

    def apply(self, aug, img, sem, track):
        """uint8 RGB [3, H, W], semantic, track -> normalised float [3, h, w] (--size), semantic, track."""
        h, w = self.size
        x = img.float()
        if aug["photo"] is not None:
            gains, offset = aug["photo"]
            x = (x * torch.tensor(gains).view(3, 1, 1) + offset).clamp(0, 255)
        x = (x - torch.tensor(self.mean).view(3, 1, 1)) / torch.tensor(self.std).view(3, 1, 1)
        if aug["scale"] != 1.0:
            fh, fw = x.shape[-2:]
            sh, sw = max(1, int(round(fh * aug["scale"]))), max(1, int(round(fw * aug["scale"])))
            x = F.interpolate(x[None], size=(sh, sw), mode="bilinear", align_corners=False)[0]
            sem, track = _nearest(sem, sh, sw), _nearest(track, sh, sw)
        x = _crop(x, aug["y0"], aug["x0"], h, w, 0.0)
        sem = _crop(sem, aug["y0"], aug["x0"], h, w, VOID)
        track = _crop(track, aug["y0"], aug["x0"], h, w, 0)
        if aug["flip"]:
            x, sem, track = x.flip(-1), sem.flip(-1), track.flip(-1)
        return x, sem, track

    def frame_count(self) -> int:
        return sum(len(s["frames"]) for s in self.sequences)

    def iter_frames(self, limit: int):
        """Up to `limit` frames spread evenly over the dataset (unaugmented semantic maps), e.g. for class
        frequencies."""
        flat = [(s, int(f)) for s, seq in enumerate(self.sequences) for f in seq["frames"]] \
            if self.frame_count() <= limit else None
        if flat is None:
            total = self.frame_count()
            picks = sorted({int(k * total / limit) for k in range(limit)})
            flat, acc, s = [], 0, 0
            for p in picks:
                while p >= acc + len(self.sequences[s]["frames"]):
                    acc += len(self.sequences[s]["frames"])
                    s += 1
                flat.append((s, int(self.sequences[s]["frames"][p - acc])))
        for s, f in flat:
            yield self.read_frame(self.sequences[s], f)

    def sequence_name(self, seq) -> str:
        return seq["name"]


# -------------------------------------------------------------------------------------------------------------
# Virtual KITTI 2

def find_scenes(root: str) -> List[str]:
    """Every <scene>/<variation> folder under root that has frames/rgb, in name order (one merged tree, as
    `mopt run` and `mopt eval` read it)."""
    found = sorted(os.path.dirname(os.path.dirname(p))
                   for p in glob.glob(os.path.join(root, "*", "*", "frames", "rgb")))
    if not found:
        raise ExportError(f"'{root}': no <scene>/<variation>/frames/rgb folders (Virtual KITTI 2 layout)")
    return found


def _vkitti_roots(root: str) -> List[str]:
    """ROOT and any vkitti* folders in it (the release's tarballs extracted side by side)."""
    extra = sorted(d for d in glob.glob(os.path.join(root, "vkitti*")) if os.path.isdir(d))
    return [root] + extra


def _first_existing(paths):
    for p in paths:
        if os.path.exists(p):
            return p
    return None


class VKitti2Dataset(SequenceDataset):
    def __init__(self, root: str, cfg: ModelConfig, camera: int = 0, **kw):
        if cfg.classes != "vkitti2" or cfg.modality != "camera":
            raise ExportError(f"'{root}': Virtual KITTI 2 data needs --classes vkitti2 (got {cfg.classes})")
        roots = _vkitti_roots(root)
        cam = f"Camera_{camera}"
        rgb_dirs = {}
        for r in roots:
            for d in glob.glob(os.path.join(r, "*", "*", "frames", "rgb", cam)):
                rel = os.path.relpath(os.path.dirname(os.path.dirname(os.path.dirname(d))), r)
                rgb_dirs.setdefault(rel, d)
        if not rgb_dirs:
            raise ExportError(f"'{root}': no <scene>/<variation>/frames/rgb/{cam} folders (Virtual KITTI 2 "
                              f"layout)")
        self.class_names = [c.name.lower() for c in cfg.class_defs()]
        seqs = []
        for rel in sorted(rgb_dirs):
            def find(*parts):
                return _first_existing([os.path.join(r, rel, *parts) for r in roots])
            cls_dir = find("frames", "classSegmentation", cam)
            ins_dir = find("frames", "instanceSegmentation", cam)
            colors = find("colors.txt") or find("textgt", "colors.txt")
            info = find("info.txt") or find("textgt", "info.txt")
            for what, p, want in (("classSegmentation", cls_dir, f"frames/classSegmentation/{cam}"),
                                  ("instanceSegmentation", ins_dir, f"frames/instanceSegmentation/{cam}"),
                                  ("textgt info.txt", info, "info.txt or textgt/info.txt")):
                if p is None:
                    raise ExportError(f"'{os.path.join(root, rel)}': no {what} ({want} under any of "
                                      f"{', '.join(roots)})")
            frames, ext = _frame_numbers(rgb_dirs[rel], "rgb_*.*", "frames")
            seqs.append(dict(name=rel, rgb=rgb_dirs[rel], ext=ext, cls=cls_dir, ins=ins_dir, colors=colors,
                             info=info, frames=frames))
        super().__init__(seqs, cfg, **kw)
        self._colour_cache = {}
        self._default_colours = {tuple(c.color): i for i, c in enumerate(cfg.class_defs())}

    def colour_table(self, seq):
        """RGB -> class id from the variation's colors.txt by class name (Undefined and unknown names void)."""
        path = seq["colors"]
        if path is None:
            return self._default_colours
        if path not in self._colour_cache:  # a few lines per variation
            table = {}
            with open(path) as f:
                for n, line in enumerate(f):
                    parts = line.split()
                    if not parts or (n == 0 and parts[0].lower() == "category"):
                        continue
                    if len(parts) != 4:
                        raise ExportError(f"'{path}' line {n + 1}: expected 'Category r g b', got {line.strip()!r}")
                    name = parts[0].lower()
                    if name in self.class_names:
                        table[tuple(int(v) for v in parts[1:])] = self.class_names.index(name)
            self._colour_cache[path] = table
        return self._colour_cache[path]

    def track_classes(self, seq) -> dict:
        """info.txt: trackID -> class id (by label name)."""
        path = seq["info"]
        out = {}
        with open(path) as f:
            for n, line in enumerate(f):
                parts = line.split()
                if not parts or (n == 0 and parts[0] == "trackID"):
                    continue
                try:
                    tid = int(parts[0])
                    label = parts[1].lower()
                except (ValueError, IndexError):
                    raise ExportError(f"'{path}' line {n + 1}: expected 'trackID label model color', got "
                                      f"{line.strip()!r}") from None
                if label not in self.class_names:
                    raise ExportError(f"'{path}' line {n + 1}: label '{parts[1]}' is not a class of the set")
                out[tid] = self.class_names.index(label)
        return out

    def read_frame(self, seq, n: int):
        img = read_rgb(os.path.join(seq["rgb"], f"rgb_{n:05d}{seq['ext']}"))
        cls_path = os.path.join(seq["cls"], f"classgt_{n:05d}.png")
        ins_path = os.path.join(seq["ins"], f"instancegt_{n:05d}.png")
        for p in (cls_path, ins_path):
            if not os.path.isfile(p):
                raise ExportError(f"'{p}': missing (needed for frame {n} of '{seq['name']}')")
        rgb = read_rgb(cls_path)
        key = (rgb[0].long() << 16) | (rgb[1].long() << 8) | rgb[2].long()
        sem = torch.full(key.shape, VOID, dtype=torch.uint8)
        for (r, g, b), cid in self.colour_table(seq).items():
            sem[key == ((r << 16) | (g << 8) | b)] = cid
        ins = torch.from_numpy(read_index_png(ins_path))
        if ins.shape != sem.shape or tuple(img.shape[1:]) != tuple(sem.shape):
            raise ExportError(f"frame {n} of '{seq['name']}': image {list(img.shape[1:])}, class "
                              f"{list(sem.shape)} and instance {list(ins.shape)} maps differ in size")
        track = torch.zeros(ins.shape, dtype=torch.int64)
        ids = [v for v in torch.unique(ins).tolist() if v > 0]
        if ids:
            classes = self.track_classes(seq)
            for v in ids:
                if v - 1 not in classes:
                    raise ExportError(f"'{ins_path}': track {v - 1} is not in '{seq['info']}'")
                track[ins == v] = (classes[v - 1] << TRACK_SHIFT) | v
        return img, sem, track


# -------------------------------------------------------------------------------------------------------------
# SemanticKITTI

def _read_matrix_lines(path: str):
    """(line number, key before a colon or None, values) of every non-empty line."""
    rows = []
    with open(path) as f:
        for n, line in enumerate(f):
            if not line.strip():
                continue
            vals = line.split(":", 1)[-1].split() if ":" in line else line.split()
            rows.append((n + 1, line.split(":", 1)[0].strip() if ":" in line else None, vals))
    return rows


def read_calib_tr(path: str) -> np.ndarray:
    """calib.txt's Tr (velodyne -> left camera) as 4x4."""
    for n, key, vals in _read_matrix_lines(path):
        if key == "Tr":
            if len(vals) != 12:
                raise ExportError(f"'{path}' line {n}: Tr needs 12 numbers, got {len(vals)}")
            return np.vstack([np.array(vals, dtype=np.float64).reshape(3, 4), [0, 0, 0, 1]])
    raise ExportError(f"'{path}': no 'Tr:' line")


def read_pose(path: str, i: int) -> np.ndarray:
    """Line i of poses.txt (3x4, camera frame) as 4x4."""
    rows = _read_matrix_lines(path)
    if i >= len(rows):
        raise ExportError(f"'{path}': {len(rows)} poses, scan {i} has none")
    n, _, vals = rows[i]
    if len(vals) != 12:
        raise ExportError(f"'{path}' line {n}: a pose needs 12 numbers, got {len(vals)}")
    return np.vstack([np.array(vals, dtype=np.float64).reshape(3, 4), [0, 0, 0, 1]])


class SemanticKittiDataset(SequenceDataset):
    modality = "lidar"

    def __init__(self, root: str, cfg: ModelConfig, **kw):
        if cfg.modality != "lidar":
            raise ExportError(f"'{root}': SemanticKITTI scans need --classes semantickitti")
        seqs = []
        for d in L.find_sequences(root):
            frames, _ = _frame_numbers(os.path.join(d, "velodyne"), "*.bin", "velodyne/*.bin scans")
            poses = os.path.join(d, "poses.txt")
            calib = os.path.join(d, "calib.txt")
            seqs.append(dict(name=os.path.basename(os.path.normpath(d)), dir=d, frames=frames,
                             poses=poses if os.path.isfile(poses) else None,
                             calib=calib if os.path.isfile(calib) else None))
        kw["flip"] = False
        super().__init__(seqs, cfg, **kw)
        if self.crop_w < 0 or self.crop_w > cfg.input_w:
            raise ExportError(f"--crop-w {self.crop_w}: expected 0 (none) .. {cfg.input_w}")

    def read_frame(self, seq, n: int):
        path = os.path.join(seq["dir"], "velodyne", f"{n:06d}.bin")
        lpath = os.path.join(seq["dir"], "labels", f"{n:06d}.label")
        if not os.path.isfile(lpath):
            raise ExportError(f"'{lpath}': missing (needed for scan '{path}')")
        pts = L.read_scan(path)
        lab = L.read_labels(lpath, pts.shape[0])
        h, w = self.size
        chans, index = L.project(pts, h, w)
        sem, raw_ins = L.pixel_labels(lab, index)
        thing = (sem != VOID) & (sem >= self.num_stuff) & (raw_ins >= 1)
        track = np.zeros((h, w), dtype=np.int64)
        track[thing] = (sem[thing].astype(np.int64) << TRACK_SHIFT) | raw_ins[thing].astype(np.int64)
        x = torch.from_numpy(L.normalise_range(chans, index))
        return x, torch.from_numpy(sem), torch.from_numpy(track)

    def pose(self, seq, n: int) -> Optional[np.ndarray]:
        """Scan n's pose in the velodyne frame, inv(Tr) P Tr (None without poses.txt and calib.txt)."""
        if seq["poses"] is None or seq["calib"] is None:
            return None
        i = int(np.searchsorted(seq["frames"], n))
        tr = read_calib_tr(seq["calib"])
        return np.linalg.inv(tr) @ read_pose(seq["poses"], i) @ tr

    def make_sample(self, s, start, rng, aug=None):
        sample = super().make_sample(s, start, rng, aug)
        seq = self.sequences[s]
        poses = [self.pose(seq, int(seq["frames"][start + k])) for k in range(self.t_w)]
        if poses[0] is not None:
            sample["poses"] = torch.from_numpy(np.stack(poses))
        return sample

    def draw(self, rng, frame_hw):
        w = frame_hw[1]
        cw = self.crop_w or w
        return dict(x0=0 if rng is None else rng.randrange(0, w - cw + 1), crop_w=cw if rng is not None else w)

    def apply(self, aug, x, sem, track):
        x0, cw = aug["x0"], aug["crop_w"]
        return x[..., x0:x0 + cw], sem[..., x0:x0 + cw], track[..., x0:x0 + cw]


# -------------------------------------------------------------------------------------------------------------
# KITTI-STEP

class KittiStepDataset(SequenceDataset):
    def __init__(self, root: str, cfg: ModelConfig, split: str = "train", **kw):
        if cfg.classes != "cityscapes":
            raise ExportError(f"'{root}': KITTI-STEP labels are Cityscapes train ids: use --classes cityscapes")
        pan_root = os.path.join(root, "panoptic_maps", split)
        if not os.path.isdir(pan_root):
            raise ExportError(f"'{root}': no panoptic_maps/{split}/ (KITTI-STEP layout)")
        seqs = []
        for d in sorted(glob.glob(os.path.join(pan_root, "*"))):
            if not os.path.isdir(d):
                continue
            name = os.path.basename(d)
            img_dir = _first_existing([os.path.join(root, "images", split, name),
                                       os.path.join(root, "training", "image_02", name)])
            if img_dir is None:
                raise ExportError(f"'{d}': no images (images/{split}/{name}/ or training/image_02/{name}/ "
                                  f"under '{root}')")
            frames, _ = _frame_numbers(d, "*.png", "panoptic PNGs")
            seqs.append(dict(name=name, pan=d, img=img_dir, frames=frames))
        if not seqs:
            raise ExportError(f"'{pan_root}': no sequence folders")
        super().__init__(seqs, cfg, **kw)
        self.num_classes = cfg.num_classes

    def read_frame(self, seq, n: int):
        img_path = os.path.join(seq["img"], f"{n:06d}.png")
        pan_path = os.path.join(seq["pan"], f"{n:06d}.png")
        if not os.path.isfile(img_path):
            raise ExportError(f"'{img_path}': missing (the image of '{pan_path}')")
        img = read_rgb(img_path)
        pan = read_rgb(pan_path).long()
        if tuple(pan.shape[1:]) != tuple(img.shape[1:]):
            raise ExportError(f"'{pan_path}': {pan.shape[2]}x{pan.shape[1]}, its image '{img_path}' is "
                              f"{img.shape[2]}x{img.shape[1]}")
        sem = pan[0]
        bad = (sem != VOID) & (sem >= self.num_classes)
        if bad.any():
            v = int(sem[bad][0])
            raise ExportError(f"'{pan_path}': semantic id {v} (R) is not a Cityscapes train id 0..18 or 255")
        inst = pan[1] * 256 + pan[2]
        thing = (sem != VOID) & (sem >= self.num_stuff) & (inst > 0)
        track = torch.where(thing, (sem << TRACK_SHIFT) | inst, torch.zeros_like(inst))
        return img, sem.to(torch.uint8), track


# -------------------------------------------------------------------------------------------------------------
# Cityscapes-VPS

VPS_IMAGE_SUFFIX = "_leftImg8bit.png"
VPS_LABEL_SUFFIX = "_gtFine_color.png"
_VPS_NAME_RE = re.compile(r"^(\d+)_(\d+)_")  # <video>_<frame>_<city>_<seq>_<frame>_...
_JSON_WS = re.compile(r"[ \t\n\r]*")
_SPAN_LEN_BITS = 24  # an annotation's span: byte offset << 24 | length


def vps_json_path(root: str, split: str) -> str:
    return os.path.join(root, f"panoptic_gt_{split}_city_vps.json")


def find_vps_root(root: str) -> Optional[str]:
    """root, or root/cityscapes_vps, where it holds panoptic_gt_*_city_vps.json or <split>/panoptic_video/."""
    for r in (root, os.path.join(root, "cityscapes_vps")):
        if glob.glob(vps_json_path(r, "*")) or glob.glob(os.path.join(r, "*", "panoptic_video")):
            return r
    return None


def scan_panoptic_json(path: str):
    """A COCO-panoptic JSON's top-level values other than 'annotations', and each annotation with its span
    (byte offset, length) in the file, so one annotation can be read again later without the rest."""
    try:
        with open(path, "rb") as f:
            text = f.read().decode("latin-1")  # one char a byte: offsets are byte offsets
    except OSError as e:
        raise ExportError(f"'{path}': cannot read: {e}") from None
    dec = json.JSONDecoder()

    def skip(i):
        return _JSON_WS.match(text, i).end()

    def need(i, ch):
        if text[i:i + 1] != ch:
            raise ExportError(f"'{path}': byte {i}: expected '{ch}' (a COCO-panoptic JSON object)")
        return skip(i + 1)

    top, annotations = {}, []
    try:
        i = need(skip(0), "{")
        while text[i:i + 1] != "}":
            key, i = dec.raw_decode(text, i)
            i = need(skip(i), ":")
            if key == "annotations":
                i = need(i, "[")
                while text[i:i + 1] != "]":
                    ann, end = dec.raw_decode(text, i)
                    annotations.append((ann, i, end - i))
                    i = skip(end)
                    if text[i:i + 1] == ",":
                        i = skip(i + 1)
                i = skip(i + 1)
            else:
                top[key], i = dec.raw_decode(text, i)
                i = skip(i)
            if text[i:i + 1] == ",":
                i = skip(i + 1)
    except json.JSONDecodeError as e:
        raise ExportError(f"'{path}': not valid JSON: {e}") from None
    return top, annotations


def read_json_span(path: str, span: int):
    """The JSON value at span (offset << 24 | length) of path."""
    offset, length = span >> _SPAN_LEN_BITS, span & ((1 << _SPAN_LEN_BITS) - 1)
    try:
        with open(path, "rb") as f:
            f.seek(offset)
            return json.loads(f.read(length))
    except OSError as e:
        raise ExportError(f"'{path}': cannot read: {e}") from None
    except ValueError:
        raise ExportError(f"'{path}': bytes {offset}..{offset + length} are no longer an annotation (the file "
                          f"changed after the dataset was opened?)") from None


class CityscapesVpsDataset(SequenceDataset):
    """Cityscapes-VPS as its preparation script writes it: ROOT/<split>/img/*_leftImg8bit.png,
    ROOT/<split>/panoptic_video/*_gtFine_color.png (RGB, segment id R + 256 G + 65536 B, 0 void) and
    ROOT/panoptic_gt_<split>_city_vps.json (COCO panoptic; category_id = Cityscapes train id). A sequence is a
    video (file name field 1), its frames the labelled frame indices (field 2), so a mini-sequence is t_w
    consecutive labelled frames. Per frame the object holds the frame index and its annotation's byte span in
    the JSON (re-read when the frame is); per video the sorted ids of its thing segments, whose rank + 1 is
    the instance of the track key (a segment id keeps its object over a video but is up to 24 bits)."""

    def __init__(self, root: str, cfg: ModelConfig, split: str = "train", **kw):
        if cfg.classes != "cityscapes":
            raise ExportError(f"'{root}': Cityscapes-VPS labels are Cityscapes train ids: use --classes cityscapes")
        root = find_vps_root(root) or root
        self.json_path = vps_json_path(root, split)
        self.image_dir = os.path.join(root, split, "img")
        self.label_dir = os.path.join(root, split, "panoptic_video")
        for p, what in ((self.json_path, "file"), (self.image_dir, "folder"), (self.label_dir, "folder")):
            if not os.path.exists(p):
                raise ExportError(f"'{root}': no {os.path.relpath(p, root)} {what} (Cityscapes-VPS layout, "
                                  f"--split {split})")
        self.num_classes = cfg.num_classes
        top, annotations = scan_panoptic_json(self.json_path)
        self._check_categories(top.get("categories", []), cfg)
        images = {n[:-len(VPS_IMAGE_SUFFIX)] for n in os.listdir(self.image_dir) if n.endswith(VPS_IMAGE_SUFFIX)}
        labels = set(os.listdir(self.label_dir))
        videos = {}  # video id -> ([frame index], [span], {thing segment id})
        for ann, offset, length in annotations:
            name = ann.get("file_name") if isinstance(ann, dict) else None
            if not isinstance(name, str):
                raise ExportError(f"'{self.json_path}': an annotation without a file_name (byte {offset})")
            where = f"'{self.json_path}', annotation '{name}'"
            m = _VPS_NAME_RE.match(name)
            if not m or not name.endswith(VPS_LABEL_SUFFIX):
                raise ExportError(f"{where}: expected <video>_<frame>_<city>_<seq>_<frame>{VPS_LABEL_SUFFIX}")
            if name not in labels:
                raise ExportError(f"'{os.path.join(self.label_dir, name)}': missing (annotated in "
                                  f"'{self.json_path}')")
            stem = name.rsplit("_", 2)[0]
            if stem not in images:
                raise ExportError(f"'{os.path.join(self.image_dir, stem + VPS_IMAGE_SUFFIX)}': missing (the image "
                                  f"of '{os.path.join(self.label_dir, name)}')")
            if length >= 1 << _SPAN_LEN_BITS:
                raise ExportError(f"{where}: {length} bytes, more than this reader's {1 << _SPAN_LEN_BITS}")
            video, frame = int(m.group(1)), int(m.group(2))
            frames, spans, things = videos.setdefault(video, ([], [], set()))
            if frame in frames:
                raise ExportError(f"{where}: frame {frame} of video {video} is annotated twice")
            frames.append(frame)
            spans.append((offset << _SPAN_LEN_BITS) | length)
            for sid, cat, crowd in self.segments(ann, where):
                if cat >= cfg.num_stuff and not crowd:
                    things.add(sid)
        if not videos:
            raise ExportError(f"'{self.json_path}': no annotations")
        seqs = []
        for video in sorted(videos):
            frames, spans, things = videos[video]
            order = np.argsort(frames)
            if len(things) >= 1 << TRACK_SHIFT:
                raise ExportError(f"'{self.json_path}': video {video} has {len(things)} thing segments, more "
                                  f"than a track key holds ({1 << TRACK_SHIFT})")
            seqs.append(dict(name=f"{video:04d}", frames=np.array(frames, dtype=np.int32)[order],
                             spans=np.array(spans, dtype=np.int64)[order],
                             things=np.array(sorted(things), dtype=np.int32)))
        super().__init__(seqs, cfg, **kw)

    def _check_categories(self, categories, cfg):
        """The JSON's categories must be the class set's train ids, things where the set has things."""
        for c in categories if isinstance(categories, list) else []:
            cid, thing = c.get("id"), c.get("isthing")
            if not isinstance(cid, int) or not 0 <= cid < cfg.num_classes:
                raise ExportError(f"'{self.json_path}': category {c.get('name')!r} has id {cid}, not a Cityscapes "
                                  f"train id 0..{cfg.num_classes - 1}")
            if thing is not None and bool(thing) != (cid >= cfg.num_stuff):
                raise ExportError(f"'{self.json_path}': category {cid} ({c.get('name')!r}) has isthing {thing}, "
                                  f"the Cityscapes train id {cid} is {'a thing' if cid >= cfg.num_stuff else 'stuff'}")

    def segments(self, ann, where: str):
        """(segment id, class, crowd) of an annotation's segments_info."""
        info = ann.get("segments_info")
        if not isinstance(info, list):
            raise ExportError(f"{where}: no segments_info list")
        out = []
        for seg in info:
            sid, cat = seg.get("id"), seg.get("category_id")
            if not isinstance(sid, int) or not 0 < sid < 1 << 24:
                raise ExportError(f"{where}: segment id {sid!r} is not an RGB id 1..{(1 << 24) - 1}")
            if not isinstance(cat, int) or not 0 <= cat < self.num_classes:
                raise ExportError(f"{where}: segment {sid} has category_id {cat!r}, not a Cityscapes train id "
                                  f"0..{self.num_classes - 1}")
            out.append((sid, cat, bool(seg.get("iscrowd", 0))))
        return out

    def read_frame(self, seq, n: int):
        i = int(np.searchsorted(seq["frames"], n))
        ann = read_json_span(self.json_path, int(seq["spans"][i]))
        name = ann["file_name"]
        label_path = os.path.join(self.label_dir, name)
        img_path = os.path.join(self.image_dir, name.rsplit("_", 2)[0] + VPS_IMAGE_SUFFIX)
        img = read_rgb(img_path)
        lab = read_rgb(label_path).long()
        if tuple(lab.shape[1:]) != tuple(img.shape[1:]):
            raise ExportError(f"'{label_path}': {lab.shape[2]}x{lab.shape[1]}, its image '{img_path}' is "
                              f"{img.shape[2]}x{img.shape[1]}")
        uniq, inverse = torch.unique(lab[0] + 256 * lab[1] + 65536 * lab[2], return_inverse=True)
        where = f"'{self.json_path}', annotation '{name}'"
        segs = {sid: (cat, crowd) for sid, cat, crowd in self.segments(ann, where)}
        sem_of = torch.full((len(uniq),), VOID, dtype=torch.uint8)
        track_of = torch.zeros(len(uniq), dtype=torch.int64)
        things = seq["things"]
        for k, sid in enumerate(uniq.tolist()):
            if sid not in segs:  # 0 and ids this file's segments_info lacks: void
                continue
            cat, crowd = segs[sid]
            sem_of[k] = cat
            if cat >= self.num_stuff and not crowd:  # crowds and stuff keep their class, no instance
                track_of[k] = (cat << TRACK_SHIFT) | (int(np.searchsorted(things, sid)) + 1)
        return img, sem_of[inverse], track_of[inverse]


# -------------------------------------------------------------------------------------------------------------

LAYOUTS = ("vkitti2", "semantickitti", "kitti-step", "cityscapes-vps")


def detect_layout(root: str) -> str:
    if os.path.isdir(os.path.join(root, "panoptic_maps")):
        return "kitti-step"
    if find_vps_root(root):
        return "cityscapes-vps"
    try:
        L.find_sequences(root)
        return "semantickitti"
    except ExportError:
        return "vkitti2"


def open_dataset(root: str, cfg: ModelConfig, layout: Optional[str] = None, split: str = "train", **kw):
    """The streaming dataset of `root` (layout: one of LAYOUTS, default from the folder and the class set)."""
    if not os.path.isdir(root):
        raise ExportError(f"'{root}': no such folder")
    if layout is None:
        layout = "semantickitti" if cfg.modality == "lidar" else detect_layout(root)
    if layout == "vkitti2":
        return VKitti2Dataset(root, cfg, **kw)
    if layout == "semantickitti":
        return SemanticKittiDataset(root, cfg, **kw)
    if layout == "kitti-step":
        return KittiStepDataset(root, cfg, split=split, **kw)
    if layout == "cityscapes-vps":
        return CityscapesVpsDataset(root, cfg, split=split, **kw)
    raise ExportError(f"unknown layout '{layout}' (known: {', '.join(LAYOUTS)})")


class StepSampler(Sampler):
    """The (epoch, index) keys this rank reads, batch after batch, from global step `start` on: each epoch
    is torch's DistributedSampler order (shuffled with seed + epoch, drop_last), so global step k holds the
    same B = ranks x batch samples for any number of ranks. An epoch is len(dataset) // B steps."""

    def __init__(self, dataset, num_replicas: int, rank: int, batch: int, seed: int, start: int, steps: int):
        self.dataset, self.num_replicas, self.rank, self.batch = dataset, num_replicas, rank, batch
        self.seed, self.start, self.steps = seed, start, steps
        self.steps_per_epoch = len(dataset) // (batch * num_replicas)
        if self.steps_per_epoch < 1:
            raise ExportError(f"{len(dataset)} mini-sequences are fewer than the global batch "
                              f"{batch * num_replicas}")

    def __len__(self):
        return max(0, self.steps - self.start) * self.batch

    def __iter__(self):
        step = self.start
        while step < self.steps:
            epoch, k = divmod(step, self.steps_per_epoch)
            ds = DistributedSampler(self.dataset, num_replicas=self.num_replicas, rank=self.rank, shuffle=True,
                                    seed=self.seed, drop_last=True)
            ds.set_epoch(epoch)
            order = list(ds)
            for j in range(k, self.steps_per_epoch):
                if step >= self.steps:
                    return
                for i in order[j * self.batch:(j + 1) * self.batch]:
                    yield (epoch, i)
                step += 1


def collate(samples):
    """A batch is the list of its mini-sequences (their instance targets differ in size)."""
    return list(samples)
