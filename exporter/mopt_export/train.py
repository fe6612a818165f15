"""Train PanopticTrackNet on Virtual KITTI 2-layout sequences (e.g. `mopt synth` output), or on SemanticKITTI-
layout LiDAR sequences (`--classes semantickitti`: 5-channel range images, lidar_data.py), on the CPU.

    cd exporter
    /usr/bin/python3 -m mopt_export.train --data /tmp/synth/train --arch tiny --size 624x188 \
        --steps 900 --seed 0 --out /tmp/ptn_train
    /usr/bin/python3 -m mopt_export.train --data /tmp/lidar/train --classes semantickitti --size 2048x64 \
        --crop-w 512 --arch tiny --steps 900 --seed 0 --out /tmp/ptn_lidar

Losses (MOPT paper, section III; L = L_semantic + L_instance + L_track):
* semantic: weighted per-pixel log loss, as loss max-pooling over the worst 25 % of the pixels of each image;
* instance: torchvision's RPN losses (objectness, proposal boxes) and RoIHeads losses (class, box, mask);
* tracking: batch-hard triplet loss, margin 0.2, over mini-sequences of t_w = 3 frames; the mask pooling uses
  the ground-truth masks (resampled to 28x28 on the GT boxes), as the paper does in training.

Optimiser: AdamW (lr 2e-3, weight decay 1e-4), linear warm-up then cosine decay; gradient norm clipped at 5.
Why: the paper's SGD schedule (lr 0.007, 90 epochs of 124K+ iterations) is for a pretrained B5 on a GPU; here a
randomly initialised tiny model has under an hour of CPU time. Adam's per-parameter step sizes converge much
faster from scratch on a short schedule, the warm-up keeps the first, large RPN/box losses from blowing up the
randomly initialised heads, and the cosine decay ends at a small lr so the last weights are the settled ones.

iABN runs in training mode with batch statistics (the 3 frames of a mini-sequence); at the end the running
statistics are re-estimated as exact averages over calibration batches (train-mode passes without gradients), so
the exported inference graph sees the statistics of the final weights. Checkpoints (model, optimiser, step,
random states) go to OUT/checkpoint.pt every --ckpt-every steps; --resume continues from it bit-for-bit in the
batch order. OUT/weights.pt is the calibrated state dict for `python3 -m mopt_export --weights`.
"""
import argparse
import ctypes
import json
import math
import os
import random
import sys
import time
from collections import OrderedDict

# torch's own OpenMP threads do the parallel work; OpenBLAS threads started from inside them oversubscribe the
# cores (a training step took 0.68 s instead of 0.51 s on 2 cores). Read when the BLAS loads, so before torch.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import torch  # noqa: E402
import torch.nn as nn
from torchvision.models.detection.image_list import ImageList
from torchvision.models.detection.roi_heads import RoIHeads, project_masks_on_boxes

from .config import ExportError, ModelConfig, parse_floats, parse_size, refuse_old_input
from .data import MiniSequenceSampler, load_scenes, make_batch
from .lidar_data import LidarScene, LidarSampler, load_lidar_scenes, make_lidar_batch
from .losses import balanced_class_weights, batch_hard_triplet_loss, semantic_loss
from .model import BOX_WEIGHTS, STRIDES, InPlaceABN, build_model

MARGIN = 0.2
T_W = 3


class _PerImageRoI(nn.Module):
    """RoIHeads' pooler interface (features dict, list of boxes per image) over the model's MultiLevelRoIAlign,
    which pools one image at a time."""

    def __init__(self, roi):
        super().__init__()
        self.roi = roi

    def forward(self, features, boxes, image_shapes):
        feats = list(features.values())
        out = [self.roi(b, [f[i:i + 1] for f in feats]) for i, b in enumerate(boxes)]
        return torch.cat(out, 0)


class _Identity(nn.Module):
    def forward(self, x):
        return x


class TrainingGraph:
    """The model plus torchvision's RPN and RoIHeads set up for training with the model's own heads.
    The wrappers are held outside the model so its state dict (and the export) stays unchanged."""

    def __init__(self, model, box_batch=256, track_jitter=0, class_weights=None):
        self.model = model
        self.track_jitter = track_jitter
        self.class_weights = class_weights
        cfg = model.cfg
        self.rpn = model._tv.rpn  # its head is model.rpn_head
        self.roi_heads = RoIHeads(_PerImageRoI(model.bbox_roi), _Identity(), model.bbox_head,
                                  0.5, 0.5, box_batch, 0.25, BOX_WEIGHTS, cfg.box_score_thresh, cfg.box_nms,
                                  cfg.max_det, _PerImageRoI(model.mask_roi), _Identity(), model.mask_head)

    def train(self, mode=True):
        self.model.train(mode)
        self.rpn.train(mode)
        self.roi_heads.train(mode)

    def losses(self, images, semantic, targets):
        """images [T, C, H_pad, W_pad]; semantic [T, H, W]; targets: per frame dict(boxes, labels, masks,
        track_ids). Returns a dict of scalar losses. The unpadded size is the targets' (H, W): the model's input
        size, or a crop of it (the network is fully convolutional)."""
        model = self.model
        size = tuple(int(v) for v in semantic.shape[-2:])
        out = model.dense(images, size)
        feats = OrderedDict((f"p{s}", out[f"fpn.p{s}"]) for s in STRIDES)
        losses = {"sem": semantic_loss(out["semantic_logits"], semantic, class_weights=self.class_weights)}
        tv_targets = [dict(boxes=t["boxes"], labels=t["labels"], masks=t["masks"]) for t in targets]
        image_list = ImageList(images, [size] * images.shape[0])
        proposals, rpn_losses = self.rpn(image_list, feats, tv_targets)
        _, roi_losses = self.roi_heads(feats, proposals, image_list.image_sizes, tv_targets)
        losses["rpn_obj"] = rpn_losses["loss_objectness"]
        losses["rpn_box"] = rpn_losses["loss_rpn_box_reg"]
        losses["cls"] = roi_losses["loss_classifier"]
        losses["box"] = roi_losses["loss_box_reg"]
        losses["mask"] = roi_losses["loss_mask"]
        losses["track"] = self.track_loss(list(feats.values()), targets)
        return losses

    def track_loss(self, feats, targets):
        """Embeddings of the GT instances of the t_w frames, mask-pooled under their GT masks, then the
        batch-hard triplet loss over (class, track ID)."""
        head = self.model.track_head
        embs, ids, classes = [], [], []
        for i, t in enumerate(targets):
            n = t["boxes"].shape[0]
            if n == 0:
                continue
            boxes, owner = t["boxes"], torch.arange(n)
            if self.track_jitter:
                # Jittered copies of the GT boxes: at inference the embedding is pooled on detected boxes.
                jb = jitter_boxes(boxes.repeat(self.track_jitter, 1), tuple(t["masks"].shape[-2:]))
                boxes, owner = torch.cat([boxes, jb]), owner.repeat(self.track_jitter + 1)
            roi_feats = self.model.mask_roi(boxes, [f[i:i + 1] for f in feats])
            m28 = project_masks_on_boxes(t["masks"], boxes, owner, 28)
            # logit(m) so that TrackHead's sigmoid gives back the resampled GT mask.
            logits = torch.logit(m28.clamp(1e-4, 1 - 1e-4)).unsqueeze(1)
            embs.append(head(logits, roi_feats, t["labels"][owner] - 1))
            ids.append(t["track_ids"][owner])
            classes.append(t["labels"][owner])
        if not embs:
            return feats[0].sum() * 0.0
        return batch_hard_triplet_loss(torch.cat(embs), torch.cat(ids), torch.cat(classes), MARGIN)


def jitter_boxes(boxes, size, shift=0.1, scale=0.15):
    """Boxes moved by up to `shift` of their size and rescaled by exp(+-scale), clipped to the image
    (torch's global RNG, so seeded and checkpointed)."""
    h, w = size
    wh = boxes[:, 2:] - boxes[:, :2]
    c = (boxes[:, :2] + boxes[:, 2:]) / 2 + (torch.rand_like(wh) * 2 - 1) * shift * wh
    wh = wh * torch.exp((torch.rand_like(wh) * 2 - 1) * scale)
    out = torch.cat([c - wh / 2, c + wh / 2], 1)
    out[:, 0::2] = out[:, 0::2].clamp(0, w)
    out[:, 1::2] = out[:, 1::2].clamp(0, h)
    return out


def reset_head_init(model, seed):
    """init_random tunes the box classifier for random-weight demos (scaled logits, background bias -2);
    for training start the predictors as torchvision does: small weights, zero biases."""
    gen = torch.Generator().manual_seed(seed + 1)
    with torch.no_grad():
        for lin, std in ((model.bbox_head.fc_cls, 0.01), (model.bbox_head.fc_reg, 0.001)):
            lin.weight.copy_(torch.randn(lin.weight.shape, generator=gen) * std)
            lin.bias.zero_()
        for conv in (model.rpn_head.rpn_cls, model.rpn_head.rpn_reg):
            conv.weight.copy_(torch.randn(conv.weight.shape, generator=gen) * 0.01)
            conv.bias.zero_()


def lr_at(step, total, base, warmup):
    if step < warmup:
        return base * (step + 1) / warmup
    t = (step - warmup) / max(1, total - warmup)
    return base * (0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * t)))


class Progress:
    """A one-line progress bar with the losses (redrawn in place on a terminal, a line every `every` steps
    otherwise)."""

    def __init__(self, total, start, every=10):
        self.total, self.start, self.every = total, start, every
        self.t0 = time.time()
        self.tty = sys.stderr.isatty()

    def update(self, step, losses, lr):
        done = step + 1
        rate = (time.time() - self.t0) / max(1, done - self.start)
        eta = rate * (self.total - done)
        width = 24
        fill = int(width * done / self.total)
        text = " ".join(f"{k} {v:.3f}" for k, v in losses.items())
        line = (f"[{'#' * fill}{'.' * (width - fill)}] {done}/{self.total} {text} lr {lr:.2e} "
                f"{rate:.2f} s/it eta {eta / 60:.1f} min")
        if self.tty:
            sys.stderr.write("\r" + line)
            sys.stderr.flush()
        elif done % self.every == 0 or done == self.total:
            print(line, file=sys.stderr, flush=True)

    def close(self):
        if self.tty:
            sys.stderr.write("\n")


def save_atomic(obj, path):
    tmp = path + ".tmp"
    torch.save(obj, tmp)
    os.replace(tmp, path)


def batch_for(scene, start, cfg, aug=False, photo=None, crop_w=0):
    """A training mini-sequence of t_w frames: camera scenes (aug = horizontal flip, photo) or LiDAR scenes
    (aug = the crop's column offset, crop_w its width, 0 = the full width)."""
    if isinstance(scene, LidarScene):
        return make_lidar_batch(scene, start, T_W, int(aug), crop_w or None)
    return make_batch(scene, start, T_W, cfg, bool(aug), photo)


@torch.no_grad()
def calibrate_bn(graph, scenes, cfg, batches):
    """Exact averages of the batch statistics over `batches` deterministic mini-sequences (first, middle and
    last t_w frames of every scene, no flip, LiDAR at the full width), with the final weights."""
    bns = [m for m in graph.model.modules() if isinstance(m, InPlaceABN)]
    old = [m.momentum for m in bns]
    for m in bns:
        m.running_mean.zero_()
        m.running_var.fill_(1.0)
    starts = []
    for s in scenes:
        for st in (0, (len(s) - T_W) // 2, len(s) - T_W):
            starts.append((s, st))
    starts = starts[:batches]
    graph.train(True)
    for k, (s, st) in enumerate(starts):
        for m in bns:
            m.momentum = 1.0 / (k + 1)  # cumulative average
        images, sem, targets = batch_for(s, st, cfg)
        graph.losses(images, sem, targets)
    for m, mo in zip(bns, old):
        m.momentum = mo
    graph.train(False)
    return len(starts)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export.train", description=__doc__.split("\n")[0])
    p.add_argument("--data", required=True,
                   help="training data: folder of <scene>/<variation> (VKITTI2 layout); with --classes "
                        "semantickitti a SemanticKITTI root (sequences/NN/velodyne, labels) or one sequence")
    p.add_argument("--out", required=True, help="output folder: checkpoint.pt, weights.pt, train_log.jsonl")
    p.add_argument("--arch", default="tiny")
    p.add_argument("--classes", default="vkitti2")
    p.add_argument("--size", default="624x188",
                   help="unpadded input WIDTHxHEIGHT = the frames' size (624x188); LiDAR: the range image "
                        "(2048x64)")
    p.add_argument("--input", help=argparse.SUPPRESS)  # the old HxW spelling: refused with the new one
    p.add_argument("--crop-w", type=int, default=0,
                   help="LiDAR: train on random crops of this many columns, one offset per mini-sequence "
                        "(0: the full width)")
    p.add_argument("--anchor-sizes", help="RPN anchor sizes P4,P8,P16,P32 (default: the modality's, "
                                          "config.ANCHOR_DEFAULTS); pass the same to the export")
    p.add_argument("--anchor-ratios", help="RPN anchor h/w ratios, comma-separated (default: the modality's)")
    p.add_argument("--steps", type=int, default=900, help="optimiser steps, one mini-sequence each (900)")
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument("--warmup", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--ckpt-every", type=int, default=50)
    p.add_argument("--snapshot-every", type=int, default=0,
                   help="also write a BN-calibrated OUT/weights_<step>.pt every this many steps (0: never)")
    p.add_argument("--calib-batches", type=int, default=24)
    p.add_argument("--photometric", type=float, default=0.0,
                   help="photometric augmentation strength: brightness +-x, channel tint +-x/2, offset +-40x "
                        "(0: none)")
    p.add_argument("--track-jitter", type=int, default=0,
                   help="also pool embeddings on this many jittered copies of each GT box (0: GT boxes only)")
    p.add_argument("--balance", type=float, default=0.0,
                   help="semantic class weights (median frequency / frequency) ** x over the training pixels, "
                        "clipped to [1, 4] (0: all 1)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    p.add_argument("--stop-after", type=int, default=0,
                   help="stop (with a checkpoint, no calibration) once this many steps are done; --resume "
                        "continues the same schedule (0: run to --steps)")
    a = p.parse_args(argv)
    try:
        return run(a)
    except ExportError as e:
        print(f"mopt_export.train: error: {e}", file=sys.stderr)
        return 1


def keep_freed_memory():
    """Have glibc keep freed blocks up to 32 MB for reuse instead of unmapping them: every step allocates the
    same large tensors, and a fresh mapping costs a page fault per 4 KB page (a 20 MB add ran 50x slower on
    fresh memory than on reused memory here)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD
    libc.mallopt(-3, 32 << 20)  # M_MMAP_THRESHOLD (glibc's maximum)


def run(a):
    torch.set_num_threads(a.threads)
    keep_freed_memory()
    refuse_old_input(a.input)
    h, w = parse_size(a.size)
    cfg = ModelConfig(arch=a.arch, classes=a.classes, input_h=h, input_w=w,
                      anchor_sizes=parse_floats(a.anchor_sizes, "--anchor-sizes"),
                      anchor_ratios=parse_floats(a.anchor_ratios, "--anchor-ratios"))
    lidar = cfg.modality == "lidar"
    if a.steps < 1:
        raise ExportError("--steps must be >= 1")
    if a.crop_w and not lidar:
        raise ExportError("--crop-w is for LiDAR range images (--classes semantickitti)")
    os.makedirs(a.out, exist_ok=True)
    t0 = time.time()
    if lidar:
        scenes = load_lidar_scenes(a.data, cfg)
    else:
        scenes = load_scenes(a.data, cfg)
        for s in scenes:
            if tuple(s.images[0].shape[1:]) != (h, w):
                raise ExportError(f"'{s.root}': frames are {s.images[0].shape[2]}x{s.images[0].shape[1]}, "
                                  f"--size {a.size} expects {w}x{h}")
    print(f"train: {len(scenes)} scenes, {sum(len(s) for s in scenes)} frames loaded in "
          f"{time.time() - t0:.1f} s; anchors {cfg.anchor_sizes} x {cfg.anchor_ratios}", file=sys.stderr)
    with open(os.path.join(a.out, "model_config.json"), "w") as f:
        json.dump(cfg.to_dict(), f, indent=1)

    torch.manual_seed(a.seed)
    model = build_model(cfg, a.seed)
    reset_head_init(model, a.seed)
    class_weights = None
    if a.balance:
        counts = torch.zeros(cfg.num_classes, dtype=torch.float64)
        for s in scenes:
            for sem in s.semantic:
                v = sem[sem != 255].long()
                counts += torch.bincount(v.flatten(), minlength=cfg.num_classes)[:cfg.num_classes].double()
        class_weights = balanced_class_weights(counts, a.balance)
        print("train: class weights " + " ".join(f"{w:.2f}" for w in class_weights.tolist()), file=sys.stderr)
    graph = TrainingGraph(model, track_jitter=a.track_jitter, class_weights=class_weights)
    decay, no_decay = [], []
    for n, prm in model.named_parameters():
        (no_decay if prm.dim() == 1 else decay).append(prm)
    opt = torch.optim.AdamW([dict(params=decay, weight_decay=a.weight_decay),
                             dict(params=no_decay, weight_decay=0.0)], lr=a.lr)
    if lidar:
        if a.photometric:
            raise ExportError("--photometric is for camera images")
        sampler = LidarSampler(scenes, T_W, a.seed, a.crop_w)
    else:
        sampler = MiniSequenceSampler(scenes, T_W, a.seed, photo=a.photometric)
    start = 0
    ckpt_path = os.path.join(a.out, "checkpoint.pt")
    if a.resume:
        if not os.path.isfile(ckpt_path):
            raise ExportError(f"--resume: '{ckpt_path}' does not exist")
        ck = torch.load(ckpt_path)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optim"])
        sampler.rng.setstate(ck["sampler"])
        torch.set_rng_state(ck["torch_rng"])
        start = ck["step"]
        print(f"train: resumed at step {start} from {ckpt_path}", file=sys.stderr)

    log = open(os.path.join(a.out, "train_log.jsonl"), "a")
    bar = Progress(a.steps, start)
    graph.train(True)
    avg = {}
    for step in range(start, a.steps):
        lr = lr_at(step, a.steps, a.lr, a.warmup)
        for g in opt.param_groups:
            g["lr"] = lr
        if lidar:
            scene, st, aug = sampler.next()
            photo, batch_info = None, dict(crop_x=aug)
        else:
            scene, st, aug, photo = sampler.next()
            batch_info = dict(flip=aug)
        images, sem, targets = batch_for(scene, st, cfg, aug, photo, a.crop_w)
        losses = graph.losses(images, sem, targets)
        total = sum(losses.values())
        if not torch.isfinite(total):
            raise ExportError(f"step {step}: loss is not finite ({ {k: float(v) for k, v in losses.items()} })")
        opt.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
        opt.step()
        vals = {k: float(v) for k, v in losses.items()}
        vals["total"] = float(total)
        for k, v in vals.items():  # running mean for the bar
            avg[k] = v if k not in avg else 0.9 * avg[k] + 0.1 * v
        bar.update(step, avg, lr)
        scene_name = os.path.basename(scene.root if lidar else os.path.dirname(scene.root))
        log.write(json.dumps(dict(step=step, lr=lr, scene=scene_name, start=st, **batch_info, **vals)) + "\n")
        done = step + 1
        if done % a.ckpt_every == 0 or done == a.steps:
            log.flush()
            save_atomic(dict(model=model.state_dict(), optim=opt.state_dict(), step=done,
                             sampler=sampler.rng.getstate(), torch_rng=torch.get_rng_state(),
                             args=vars(a)), ckpt_path)
        if a.stop_after and done >= a.stop_after and done < a.steps:
            save_atomic(dict(model=model.state_dict(), optim=opt.state_dict(), step=done,
                             sampler=sampler.rng.getstate(), torch_rng=torch.get_rng_state(),
                             args=vars(a)), ckpt_path)
            bar.close()
            log.close()
            print(f"train: stopped after step {done}; continue with --resume", file=sys.stderr)
            return 0
        if a.snapshot_every and done % a.snapshot_every == 0 and done < a.steps:
            snap = _calibrated_copy(model, cfg, scenes, a.calib_batches)
            save_atomic(snap, os.path.join(a.out, f"weights_{done}.pt"))
            graph.train(True)
    bar.close()
    log.close()
    n = calibrate_bn(graph, scenes, cfg, a.calib_batches)
    save_atomic(model.state_dict(), os.path.join(a.out, "weights.pt"))
    print(f"train: {a.steps} steps done in {(time.time() - t0) / 60:.1f} min; iABN statistics from {n} "
          f"calibration mini-sequences; wrote {os.path.join(a.out, 'weights.pt')}", file=sys.stderr)
    return 0


def _calibrated_copy(model, cfg, scenes, batches):
    """A snapshot's state dict with calibrated statistics, leaving the training model's own untouched."""
    import copy
    m2 = copy.deepcopy(model)
    n = calibrate_bn(TrainingGraph(m2), scenes, cfg, batches)
    del n
    return m2.state_dict()


if __name__ == "__main__":
    random.seed(0)
    sys.exit(main())
