"""Virtual KITTI 2-layout sequences (as `mopt synth` writes them) for training: images, semantic targets and
per-instance targets (boxes, labels, masks, track IDs), and a sampler of mini-sequences of t_w frames.

Layout: DIR/SceneNN/<variation>/frames/{rgb,classSegmentation,instanceSegmentation}/Camera_0/*, colors.txt
(class colours) per variation. Class ids follow the project's convention (config.VKITTI2: 11 stuff, 3 things);
a colour that is not in the class set (Undefined) is void (255) and ignored by the losses.
"""
import glob
import os
import random
import re
from typing import Dict, List

import torch
from torchvision.io import read_image

from .config import ExportError, ModelConfig

VOID = 255
_FRAME_RE = re.compile(r"_(\d+)\.(png|jpg|jpeg)$", re.IGNORECASE)


def _read(path):
    try:
        return read_image(path)
    except RuntimeError as e:  # e.g. 16-bit PNGs (synth sequences of > 255 tracks), corrupt files
        raise ExportError(f"'{path}': cannot read: {e}") from None


def _frame_number(path):
    m = _FRAME_RE.search(os.path.basename(path))
    if not m:
        raise ExportError(f"'{path}': no frame number in the file name")
    return int(m.group(1))


def _sorted_frames(pattern):
    return sorted(glob.glob(pattern), key=_frame_number)


class Scene:
    """One sequence held in memory as uint8 tensors (small synthetic data: ~0.4 MB a frame at 624x188)."""

    def __init__(self, root: str, cfg: ModelConfig, camera: int = 0):
        self.root = root
        cam = f"Camera_{camera}"
        rgb = _sorted_frames(os.path.join(root, "frames", "rgb", cam, "rgb_*.*"))
        if not rgb:
            raise ExportError(f"'{root}': no frames/rgb/{cam}/rgb_*.jpg|png")
        self.names = []
        self.images, self.semantic, self.instances = [], [], []
        colour_to_id = {c.color: i for i, c in enumerate(cfg.class_defs())}
        num_stuff = cfg.num_stuff
        for path in rgb:
            n = _frame_number(path)
            cls_path = os.path.join(root, "frames", "classSegmentation", cam, f"classgt_{n:05d}.png")
            ins_path = os.path.join(root, "frames", "instanceSegmentation", cam, f"instancegt_{n:05d}.png")
            for p in (cls_path, ins_path):
                if not os.path.isfile(p):
                    raise ExportError(f"'{p}': missing (needed for frame {n} of '{root}')")
            img = _read(path)
            if img.shape[0] != 3:
                raise ExportError(f"'{path}': expected a 3-channel image, got {img.shape[0]} channels")
            sem = _colours_to_ids(_read(cls_path), colour_to_id, cls_path)
            ins = _read(ins_path).to(torch.int32)
            if ins.shape[0] != 1 or ins.shape[1:] != img.shape[1:] or sem.shape != img.shape[1:]:
                raise ExportError(f"frame {n} of '{root}': image, class and instance maps differ in size")
            self.names.append(n)
            self.images.append(img)
            self.semantic.append(sem)
            self.instances.append(_instances(sem, ins[0], num_stuff))

    def __len__(self):
        return len(self.images)


def _colours_to_ids(rgb: torch.Tensor, colour_to_id: Dict, path: str) -> torch.Tensor:
    if rgb.shape[0] != 3:
        raise ExportError(f"'{path}': class map must be RGB")
    key = (rgb[0].long() << 16) | (rgb[1].long() << 8) | rgb[2].long()
    out = torch.full(key.shape, VOID, dtype=torch.uint8)
    for (r, g, b), cid in colour_to_id.items():
        out[key == ((r << 16) | (g << 8) | b)] = cid
    return out


def _instances(sem: torch.Tensor, ins: torch.Tensor, num_stuff: int):
    """Per visible thing instance: track ID (instance value - 1), class (majority of its pixels), box, mask."""
    tracks, labels, boxes, masks = [], [], [], []
    for v in torch.unique(ins).tolist():
        if v == 0:
            continue
        m = ins == v
        cls = sem[m]
        cls = cls[(cls >= num_stuff) & (cls != VOID)]
        if cls.numel() == 0:
            continue  # an instance id on stuff pixels only: not a thing
        c = int(torch.mode(cls.long()).values)
        ys, xs = torch.where(m)
        tracks.append(v - 1)
        labels.append(c - num_stuff + 1)  # torchvision labels: 1..N_thing, 0 = background
        boxes.append([xs.min().item(), ys.min().item(), xs.max().item() + 1.0, ys.max().item() + 1.0])
        masks.append(m)
    h, w = ins.shape
    return dict(track_ids=torch.tensor(tracks, dtype=torch.int64),
                labels=torch.tensor(labels, dtype=torch.int64),
                boxes=torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4),
                masks=torch.stack(masks).to(torch.uint8) if masks else torch.zeros((0, h, w), dtype=torch.uint8))


def find_scenes(root: str) -> List[str]:
    """Every <scene>/<variation> folder under root that has frames/rgb, in name order."""
    found = sorted(os.path.dirname(os.path.dirname(p))
                   for p in glob.glob(os.path.join(root, "*", "*", "frames", "rgb")))
    if not found:
        raise ExportError(f"'{root}': no <scene>/<variation>/frames/rgb folders (Virtual KITTI 2 layout)")
    return found


def load_scenes(root: str, cfg: ModelConfig) -> List[Scene]:
    return [Scene(p, cfg) for p in find_scenes(root)]


def normalise(img_u8: torch.Tensor, cfg: ModelConfig, photo=None) -> torch.Tensor:
    """[3, H, W] uint8 RGB -> [3, H_pad, W_pad] float: (v - mean) / std, zero padding bottom/right, as the
    runtime's preprocessing does. photo = (per-channel gains, offset): v * gain + offset, clipped to 0..255,
    first (photometric augmentation)."""
    mean, std = cfg.mean_std()
    x = img_u8.float()
    if photo is not None:
        gains, offset = photo
        x = (x * torch.tensor(gains).view(3, 1, 1) + offset).clamp(0, 255)
    x = (x - torch.tensor(mean).view(3, 1, 1)) / torch.tensor(std).view(3, 1, 1)
    h, w = x.shape[1:]
    return torch.nn.functional.pad(x, [0, cfg.pad_w - w, 0, cfg.pad_h - h])


def make_batch(scene: Scene, start: int, t_w: int, cfg: ModelConfig, flip: bool, photo=None):
    """t_w consecutive frames of one scene: padded images [t_w, 3, H_pad, W_pad], semantic targets
    [t_w, H, W] (int64, 255 void) and per-frame instance targets (boxes, labels, masks, track_ids)."""
    imgs, sems, targets = [], [], []
    for i in range(start, start + t_w):
        img, sem, inst = scene.images[i], scene.semantic[i], dict(scene.instances[i])
        if flip:
            w = img.shape[-1]
            img, sem = img.flip(-1), sem.flip(-1)
            b = inst["boxes"].clone()
            b[:, 0], b[:, 2] = w - inst["boxes"][:, 2], w - inst["boxes"][:, 0]
            inst["boxes"], inst["masks"] = b, inst["masks"].flip(-1)
        imgs.append(normalise(img, cfg, photo))
        sems.append(sem.long())
        targets.append(inst)
    return torch.stack(imgs), torch.stack(sems), targets


class MiniSequenceSampler:
    """Seeded random mini-sequences: a scene, a start frame, and a horizontal flip for all t_w frames.
    The state (a random.Random) is saved in checkpoints so a resumed run draws the same batches."""

    def __init__(self, scenes: List[Scene], t_w: int, seed: int, flip: bool = True, photo: float = 0.0):
        usable = [s for s in scenes if len(s) >= t_w]
        if not usable:
            raise ExportError(f"no scene has at least t_w = {t_w} frames")
        self.scenes, self.t_w, self.flip, self.photo = usable, t_w, flip, photo
        self.rng = random.Random(seed)

    def next(self):
        s = self.rng.choice(self.scenes)
        start = self.rng.randrange(0, len(s) - self.t_w + 1)
        flip = self.flip and self.rng.random() < 0.5
        if not self.photo:
            return s, start, flip, None
        # One brightness/tint change for the whole mini-sequence: overall gain, per-channel tint, offset.
        g = 1.0 + self.photo * (2 * self.rng.random() - 1)
        gains = [g * (1.0 + 0.5 * self.photo * (2 * self.rng.random() - 1)) for _ in range(3)]
        offset = 40.0 * self.photo * (2 * self.rng.random() - 1)
        return s, start, flip, (gains, offset)
