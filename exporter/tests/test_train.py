"""Training code: the losses on hand-computed cases, the data reader on a tiny hand-made scene, and a short
seeded run that resumes bit-for-bit from its checkpoint."""
import math
import os

import numpy as np
import pytest
import torch
from torchvision.io import write_png

from mopt_export.config import VKITTI2, ModelConfig
from mopt_export.data import VOID, MiniSequenceSampler, Scene, make_batch
from mopt_export.losses import balanced_class_weights, batch_hard_triplet_loss, semantic_loss
from mopt_export import train


def test_triplet_hand_computed():
    # 1-D embeddings. Track 7: 0.0, 0.3; track 8: 1.0 (same class); track 9 another class at 0.05.
    emb = torch.tensor([[0.0], [0.3], [1.0], [0.05]])
    ids = torch.tensor([7, 7, 8, 9])
    cls = torch.tensor([2, 2, 2, 3])
    # s0: pos 0.3, neg 1.0 -> max(0.3 - 1.0 + 0.2, 0) = 0
    # s1: pos 0.3, neg 0.7 -> 0
    # s2: pos 0 (alone), neg 0.7 -> 0
    # s3: no negative of class 3 -> left out
    assert batch_hard_triplet_loss(emb, ids, cls, 0.2).item() == pytest.approx(0.0, abs=1e-5)
    emb = torch.tensor([[0.0], [0.5], [0.6], [0.05]])
    # s0: pos 0.5, neg 0.6 -> 0.1; s1: pos 0.5, neg 0.1 -> 0.6; s2: pos 0, neg 0.1 -> 0.1
    assert batch_hard_triplet_loss(emb, ids, cls, 0.2).item() == pytest.approx((0.1 + 0.6 + 0.1) / 3, abs=1e-5)


def test_triplet_no_negative_is_zero_with_gradient():
    emb = torch.tensor([[0.0, 1.0], [2.0, 0.0]], requires_grad=True)
    loss = batch_hard_triplet_loss(emb, torch.tensor([1, 1]), torch.tensor([0, 0]))
    loss.backward()
    assert loss.item() == 0.0 and emb.grad is not None


def test_semantic_loss_worst_quarter_and_void():
    # 1 image, 2 classes, 8 pixels; logits 0 everywhere except pixel i where class 0 gets logit i.
    logits = torch.zeros(1, 2, 1, 8)
    logits[0, 0, 0] = torch.arange(8, dtype=torch.float32)
    target = torch.zeros(1, 1, 8, dtype=torch.int64)
    target[0, 0, 0] = VOID  # the worst pixel (-log 0.5) is void: ignored
    per = [math.log(1 + math.exp(-i)) for i in range(8)]
    # 7 valid pixels, k = int(7 * 0.25) = 1: the worst valid one is pixel 1
    assert semantic_loss(logits, target).item() == pytest.approx(per[1], rel=1e-5)
    assert semantic_loss(logits, target, 1.0).item() == pytest.approx(sum(per[1:]) / 7, rel=1e-5)


def test_balanced_class_weights_hand_computed():
    # present counts 400, 100, 25, 4, 1: median 25
    w = balanced_class_weights(torch.tensor([400.0, 100.0, 25.0, 0.0, 4.0, 1.0]), power=0.5, cap=4.0)
    # (25/400)^.5 = 0.25 -> 1; (25/100)^.5 = 0.5 -> 1; 1; absent -> 1; (25/4)^.5 = 2.5; 5 -> cap 4
    assert w.tolist() == pytest.approx([1.0, 1.0, 1.0, 1.0, 2.5, 4.0], rel=1e-6)


def test_semantic_loss_class_weights_scale_pixels():
    # 2 pixels, both class 1 with logits 0 (loss log 2 each); weight 3 on class 1 triples the loss.
    logits = torch.zeros(1, 2, 1, 2)
    target = torch.ones(1, 1, 2, dtype=torch.int64)
    plain = semantic_loss(logits, target, 1.0)
    weighted = semantic_loss(logits, target, 1.0, class_weights=torch.tensor([1.0, 3.0]))
    assert plain.item() == pytest.approx(math.log(2), rel=1e-6)
    assert weighted.item() == pytest.approx(3 * math.log(2), rel=1e-6)


def _write_scene(root, frames=4, h=64, w=128):
    """A hand-made scene: road below, sky above, a Car (track 0) moving right, a Van (track 3) fixed,
    an Undefined (black) pixel block."""
    clone = os.path.join(root, "Scene01", "clone")
    d = {k: os.path.join(clone, "frames", k, "Camera_0") for k in ("rgb", "classSegmentation",
                                                                     "instanceSegmentation")}
    for p in d.values():
        os.makedirs(p)
    col = {c.name: c.color for c in VKITTI2}
    for f in range(frames):
        cls = np.zeros((h, w, 3), np.uint8)
        cls[: h // 2] = col["Sky"]
        cls[h // 2:] = col["Road"]
        ins = np.zeros((h, w), np.uint8)
        x0 = 10 + 5 * f
        cls[30:50, x0:x0 + 20] = col["Car"]
        ins[30:50, x0:x0 + 20] = 1
        cls[20:40, 90:110] = col["Van"]
        ins[20:40, 90:110] = 4
        cls[0:4, 0:4] = 0  # Undefined
        rgb = (cls // 2 + 20).astype(np.uint8)
        write_png(torch.from_numpy(rgb).permute(2, 0, 1).contiguous(), os.path.join(d["rgb"], f"rgb_{f:05d}.png"))
        write_png(torch.from_numpy(cls).permute(2, 0, 1).contiguous(),
                  os.path.join(d["classSegmentation"], f"classgt_{f:05d}.png"))
        write_png(torch.from_numpy(ins)[None].contiguous(),
                  os.path.join(d["instanceSegmentation"], f"instancegt_{f:05d}.png"))
    return root


def test_scene_targets(tmp_path):
    root = _write_scene(str(tmp_path))
    cfg = ModelConfig(arch="tiny", input_h=64, input_w=128)
    s = Scene(os.path.join(root, "Scene01", "clone"), cfg)
    assert len(s) == 4 and s.names == [0, 1, 2, 3]
    assert s.semantic[0][0, 0].item() == VOID and s.semantic[0][10, 60].item() == 1 and \
        s.semantic[0][60, 5].item() == 5
    inst = s.instances[2]
    assert inst["track_ids"].tolist() == [0, 3]
    assert inst["labels"].tolist() == [2, 3]  # Car = class 12 -> label 2, Van = 13 -> 3
    assert inst["boxes"].tolist() == [[20.0, 30.0, 40.0, 50.0], [90.0, 20.0, 110.0, 40.0]]
    assert inst["masks"].shape == (2, 64, 128) and int(inst["masks"][0].sum()) == 400
    images, sem, targets = make_batch(s, 1, 3, cfg, flip=True)
    assert images.shape == (3, 3, 64, 128) and sem.shape == (3, 64, 128)
    # flipped: the Van box [90, 110) becomes [18, 38)
    assert targets[0]["boxes"][1].tolist() == [18.0, 20.0, 38.0, 40.0]
    assert sem[0, 0, 127].item() == VOID


def test_short_run_resumes_exactly(tmp_path):
    root = _write_scene(str(tmp_path / "data"))
    common = ["--data", root, "--size", "128x64", "--threads", "1", "--calib-batches", "2", "--warmup", "2",
              "--ckpt-every", "1"]
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    assert train.main(common + ["--out", a, "--steps", "3"]) == 0
    # b: the same schedule (3 steps), stopped after the 2nd-step checkpoint, then resumed.
    assert train.main(common + ["--out", b, "--steps", "3"]) == 0
    ck = torch.load(os.path.join(b, "checkpoint.pt"))
    assert ck["step"] == 3
    wa = torch.load(os.path.join(a, "weights.pt"))
    wb = torch.load(os.path.join(b, "weights.pt"))
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k  # seeded: the same run twice gives the same weights
    # Resume: c stops after step 2 (checkpoint), then a second process resumes it to step 3.
    c = str(tmp_path / "c")
    assert train.main(common + ["--out", c, "--steps", "3", "--stop-after", "2"]) == 0
    assert torch.load(os.path.join(c, "checkpoint.pt"))["step"] == 2
    assert not os.path.exists(os.path.join(c, "weights.pt"))
    assert train.main(common + ["--out", c, "--steps", "3", "--resume"]) == 0
    wc = torch.load(os.path.join(c, "weights.pt"))
    changed = [k for k in wa if not torch.equal(wa[k], wc[k])]
    assert not changed, changed[:5]
    lines = open(os.path.join(a, "train_log.jsonl")).read().splitlines()
    assert len(lines) == 3


def test_bad_data_is_a_clear_error(tmp_path, capsys):
    assert train.main(["--data", str(tmp_path), "--out", str(tmp_path / "o"), "--steps", "1"]) == 1
    assert "no <scene>/<variation>/frames/rgb" in capsys.readouterr().err


def test_sampler_is_seeded(tmp_path):
    root = _write_scene(str(tmp_path))
    s = Scene(os.path.join(root, "Scene01", "clone"), ModelConfig(arch="tiny", input_h=64, input_w=128))
    d1 = [MiniSequenceSampler([s], 3, 5).next()[1:3] for _ in range(1)]
    a, b = MiniSequenceSampler([s], 3, 5), MiniSequenceSampler([s], 3, 5)
    assert [a.next()[1:] for _ in range(6)] == [b.next()[1:] for _ in range(6)]
    assert all(0 <= st <= 1 for st, _ in d1)


def test_jitter_boxes_bounds():
    torch.manual_seed(0)
    b = torch.tensor([[100.0, 100.0, 140.0, 120.0]]).repeat(200, 1)
    j = train.jitter_boxes(b, (400, 400))
    w, h = j[:, 2] - j[:, 0], j[:, 3] - j[:, 1]
    cx = (j[:, 0] + j[:, 2]) / 2
    assert (w >= 40 * math.exp(-0.15) - 1e-4).all() and (w <= 40 * math.exp(0.15) + 1e-4).all()
    assert (h >= 20 * math.exp(-0.15) - 1e-4).all() and (h <= 20 * math.exp(0.15) + 1e-4).all()
    assert ((cx - 120).abs() <= 4 + 1e-4).all() and w.std() > 0.5  # it does move them
    edge = train.jitter_boxes(torch.tensor([[0.0, 0.0, 60.0, 40.0]]).repeat(50, 1), (40, 60))
    assert (edge[:, 0] >= 0).all() and (edge[:, 2] <= 60).all() and (edge[:, 3] <= 40).all()


def test_photometric_gain_and_clip(tmp_path):
    root = _write_scene(str(tmp_path))
    cfg = ModelConfig(arch="tiny", input_h=64, input_w=128)
    s = Scene(os.path.join(root, "Scene01", "clone"), cfg)
    plain, _, _ = make_batch(s, 0, 3, cfg, False)
    same, _, _ = make_batch(s, 0, 3, cfg, False, ([1.0, 1.0, 1.0], 0.0))
    assert torch.equal(plain, same)
    bright, _, _ = make_batch(s, 0, 3, cfg, False, ([10.0, 10.0, 10.0], 0.0))
    # every pixel clipped to 255: (255 - mean) / std per channel; padding stays 0
    assert bright[0, 0, 10, 60].item() == pytest.approx((255 - 123.675) / 58.395, rel=1e-6)  # sky, 65 * 10
    assert bright[0, 0, 0, 0].item() == pytest.approx((200 - 123.675) / 58.395, rel=1e-6)  # void block, 20 * 10
    sampler = MiniSequenceSampler([s], 3, 1, photo=0.2)
    for _ in range(20):
        _, _, _, (gains, offset) = sampler.next()
        assert all(0.8 * 0.9 - 1e-9 <= g <= 1.2 * 1.1 + 1e-9 for g in gains) and abs(offset) <= 8.0


def test_unreadable_frame_names_the_file(tmp_path):
    root = _write_scene(str(tmp_path))
    bad = os.path.join(root, "Scene01", "clone", "frames", "instanceSegmentation", "Camera_0", "instancegt_00002.png")
    with open(bad, "wb") as f:
        f.write(b"not a png")
    from mopt_export.config import ExportError
    with pytest.raises(ExportError, match="instancegt_00002.png': cannot read"):
        Scene(os.path.join(root, "Scene01", "clone"), ModelConfig(arch="tiny", input_h=64, input_w=128))
