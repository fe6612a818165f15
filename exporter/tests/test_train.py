"""Training code: the losses on hand-computed cases, the Virtual KITTI 2 reader on a tiny hand-made scene, the
schedules, a seeded run stopped at step 7 and resumed that ends where the uninterrupted one does, 2 gloo ranks
against 1 process, the device/precision options, and the torchvision backbone mapping."""
import json
import math
import os
import socket
import subprocess
import sys

import numpy as np
import pytest
import torch
from torchvision.io import write_png

from mopt_export.config import VKITTI2, ModelConfig
from mopt_export.config import ExportError
from mopt_export.datasets import VOID, StepSampler, VKitti2Dataset, sample_seed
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


def _write_scene(root, frames=4, h=64, w=128, scene="Scene01"):
    """A hand-made scene: road below, sky above, a Car (track 0) moving right, a Van (track 3) fixed,
    an Undefined (black) pixel block; textgt/info.txt lists the tracks as `mopt synth` writes it."""
    clone = os.path.join(root, scene, "clone")
    d = {k: os.path.join(clone, "frames", k, "Camera_0") for k in ("rgb", "classSegmentation",
                                                                     "instanceSegmentation")}
    for p in d.values():
        os.makedirs(p)
    os.makedirs(os.path.join(clone, "textgt"))
    with open(os.path.join(clone, "textgt", "info.txt"), "w") as f:
        f.write("trackID label model color\n0 Car Sedan4Door Red\n1 Truck Lorry Blue\n2 Car Coupe Black\n"
                "3 Van Minivan Silver\n")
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


def _dataset(root, **kw):
    cfg = ModelConfig(arch="tiny", input_h=64, input_w=128)
    return VKitti2Dataset(root, cfg, **kw)


PLAIN = dict(scale=1.0, y0=0, x0=0, flip=False, photo=None)


def test_scene_targets(tmp_path):
    ds = _dataset(_write_scene(str(tmp_path)))
    seq = ds.sequences[0]
    assert len(ds) == 2 and seq["frames"].tolist() == [0, 1, 2, 3]
    _, sem, _ = ds.read_frame(seq, 0)
    assert sem[0, 0].item() == VOID and sem[10, 60].item() == 1 and sem[60, 5].item() == 5
    inst = ds.make_sample(0, 1, None)["targets"][1]  # frame 2
    # track keys: class << 16 | instance PNG value (Car = class 12, value 1; Van = 13, value 4)
    assert inst["track_ids"].tolist() == [(12 << 16) | 1, (13 << 16) | 4]
    assert inst["labels"].tolist() == [2, 3]  # Car = class 12 -> label 2, Van = 13 -> 3
    assert inst["boxes"].tolist() == [[20.0, 30.0, 40.0, 50.0], [90.0, 20.0, 110.0, 40.0]]
    assert inst["masks"].shape == (2, 64, 128) and int(inst["masks"][0].sum()) == 400
    s = ds.make_sample(0, 1, None, dict(PLAIN, flip=True))
    assert s["images"].shape == (3, 3, 64, 128) and s["semantic"].shape == (3, 64, 128)
    # flipped: the Van box [90, 110) becomes [18, 38)
    assert s["targets"][0]["boxes"][1].tolist() == [18.0, 20.0, 38.0, 40.0]
    assert s["semantic"][0, 0, 127].item() == VOID


def test_scale_and_crop_shared_by_the_frames(tmp_path):
    ds = _dataset(_write_scene(str(tmp_path)), scale=(0.5, 2.0))
    # x2, then the 128x64 window at (y 40, x 100): the Van (rows 20..39, cols 90..109) -> rows 40..79, cols
    # 180..219 of the scaled frame -> rows 0..39, cols 80..119 of the crop; the Car leaves the window.
    s = ds.make_sample(0, 0, None, dict(PLAIN, scale=2.0, y0=40, x0=100))
    for t in s["targets"]:
        assert t["labels"].tolist() == [3] and t["boxes"].tolist() == [[80.0, 0.0, 120.0, 40.0]]
    assert s["semantic"][0, 0, 80].item() == 13 and s["semantic"][0, 0, 79].item() == 1 and s["semantic"][0, 0, 120].item() == 1  # Van, Sky
    # x0.5: the frame is 64x32 inside the 128x64 crop; the rest is void and zero input
    s = ds.make_sample(0, 0, None, dict(PLAIN, scale=0.5))
    assert s["semantic"][0, 32:].eq(VOID).all() and s["semantic"][0, :, 64:].eq(VOID).all()
    assert s["images"][0, :, 32:].abs().sum() == 0
    assert s["targets"][2]["boxes"].tolist() == [[10.0, 15.0, 20.0, 25.0], [45.0, 10.0, 55.0, 20.0]]
    # drawn parameters: one per mini-sequence, the same for every reader of (epoch, index)
    a, b = ds[(3, 1)], ds[(3, 1)]
    assert a["aug"] == b["aug"] and torch.equal(a["images"], b["images"]) and 0.5 <= a["aug"]["scale"] <= 2.0
    assert ds[(4, 1)]["aug"] != a["aug"]


def test_step_sampler_same_global_batches_for_any_rank_count():
    data = list(range(10))
    one = list(StepSampler(data, 1, 0, 4, seed=3, start=0, steps=5))
    two = [list(StepSampler(data, 2, r, 2, seed=3, start=0, steps=5)) for r in range(2)]
    for k in range(5):  # 2 steps an epoch (10 // 4): epochs 0, 0, 1, 1, 2
        assert sorted(one[4 * k:4 * k + 4]) == sorted(two[0][2 * k:2 * k + 2] + two[1][2 * k:2 * k + 2])
        assert {e for e, _ in one[4 * k:4 * k + 4]} == {k // 2}
    # a resumed sampler starts at its step
    assert list(StepSampler(data, 1, 0, 4, seed=3, start=3, steps=5)) == one[12:]
    assert sample_seed(0, 1, 2) != sample_seed(0, 2, 1)


def test_schedules():
    assert train.multistep_lr_at(0, 0.007, 500, (100_000, 124_000)) == pytest.approx(0.007 / 3)
    assert train.multistep_lr_at(500, 0.007, 500, (100_000, 124_000)) == pytest.approx(0.007)
    assert train.multistep_lr_at(100_000, 0.007, 500, (100_000, 124_000)) == pytest.approx(0.0007)
    assert train.multistep_lr_at(124_000, 0.007, 500, (100_000, 124_000)) == pytest.approx(0.00007)
    assert train.PAPER_LR_STEPS == {"vkitti2": (100_000, 124_000), "semantickitti": (31_000, 38_000)}
    assert train.lr_at(29, 900, 2e-3, 30) == pytest.approx(2e-3) and train.lr_at(899, 900, 2e-3, 30) < 1.1e-4


COMMON = ["--size", "128x64", "--threads", "1", "--calib-batches", "2", "--warmup", "2"]


def _weights(out):
    return torch.load(os.path.join(out, "weights.pt"))


def test_stop_at_7_and_resume_equals_uninterrupted_12(tmp_path):
    root = _write_scene(str(tmp_path / "data"))
    _write_scene(root, frames=5, scene="Scene02")
    common = ["--data", root, "--steps", "12", "--ckpt-every", "5", "--photometric", "0.2", "--track-jitter", "1",
              "--scale-jitter", "0.75,1.25", "--recipe", "paper"] + COMMON
    a, c = str(tmp_path / "a"), str(tmp_path / "c")
    assert train.main(common + ["--out", a]) == 0
    # c: stopped after step 7 (checkpoint), then resumed to 12 by a new call with 2 DataLoader workers.
    assert train.main(common + ["--out", c, "--stop-after", "7"]) == 0
    ck = torch.load(os.path.join(c, "checkpoint.pt"))
    assert ck["step"] == 7 and ck["sampler"] == dict(seed=0, epoch=1, position=2)  # 5 mini-sequences an epoch
    assert set(ck["optim"]["state"]) and "momentum_buffer" in next(iter(ck["optim"]["state"].values()))
    assert not os.path.exists(os.path.join(c, "weights.pt"))
    assert train.main(common + ["--out", c, "--resume", "--workers", "2"]) == 0
    wa, wc = _weights(a), _weights(c)
    changed = [k for k in wa if not torch.equal(wa[k], wc[k])]
    assert not changed, changed[:5]  # exact: every sample's randomness is a function of (seed, epoch, index)
    la = [json.loads(x) for x in open(os.path.join(a, "train_log.jsonl"))]
    lc = [json.loads(x) for x in open(os.path.join(c, "train_log.jsonl"))]
    assert [r["step"] for r in lc] == list(range(12)) and [r["total"] for r in la] == [r["total"] for r in lc]
    assert len({r["batch"][0]["aug"]["scale"] for r in la}) > 1
    assert train.main(common + ["--out", c, "--resume", "--batch", "2"]) == 1  # another data order: refused


def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_gloo_ranks_equal_one_process_with_the_global_batch(tmp_path):
    """2 ranks x 1 mini-sequence against 1 process x 2, 5 AdamW steps, in float64: in float32 the two
    differ only by rounding at step 0 (relative L2 gradient difference 2e-4; 1.06 without synchronised iABN),
    but rounding flips proposal top-k/NMS and hardest-triplet choices within a few steps, after which the runs
    go their own ways. In float64 the parameters agree to ~1e-11 of how far they moved."""
    root = _write_scene(str(tmp_path / "data"))
    _write_scene(root, frames=5, scene="Scene02")
    common = ["--data", root, "--steps", "5", "--batch", "2", "--float64", "--track-jitter", "1"] + COMMON
    one, two = str(tmp_path / "one"), str(tmp_path / "two")
    assert train.main(common + ["--out", one]) == 0
    env = dict(os.environ, PYTHONPATH=os.path.abspath(os.path.join(os.path.dirname(__file__), "..")),
               OMP_NUM_THREADS="1")
    # --redirects/--tee: Debian's torch 1.13 under Python 3.11 mis-parses their default "0" (IntFlag).
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--redirects", "1", "--tee", "1",
           "--master_addr", "127.0.0.1", "--master_port", str(_free_port()), "-m", "mopt_export.train"] + common + \
        ["--out", two]
    r = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "DistributedDataParallel over 2 ranks (gloo)" in r.stderr
    init = train.build_model(ModelConfig(arch="tiny", input_h=64, input_w=128), 0)
    train.reset_head_init(init, 0)
    w0 = {k: v.double() for k, v in init.state_dict().items()}
    pa = torch.load(os.path.join(one, "checkpoint.pt"))["model"]
    pb = torch.load(os.path.join(two, "checkpoint.pt"))["model"]
    keys = [k for k in pa if pa[k].is_floating_point() and "running" not in k]
    moved = math.sqrt(sum(float((pa[k] - w0[k]).pow(2).sum()) for k in keys))
    diff = math.sqrt(sum(float((pa[k] - pb[k]).pow(2).sum()) for k in keys))
    assert moved > 0.05 and diff / moved < 1e-8, (diff, moved)
    # Only rank 0 wrote; the calibrated weights (rank 0's pass over the same windows) agree too.
    wa, wb = _weights(one), _weights(two)
    assert max(float((wa[k].double() - wb[k].double()).abs().max()) for k in wa if wa[k].is_floating_point()) < 1e-5
    assert len(open(os.path.join(two, "train_log.jsonl")).read().splitlines()) == 5


def test_bf16_autocast_on_cpu_trains_and_writes_float32(tmp_path):
    root = _write_scene(str(tmp_path / "data"))
    out = str(tmp_path / "o")
    assert train.main(["--data", root, "--out", out, "--steps", "2", "--amp", "bf16"] + COMMON) == 0
    assert all(v.dtype == torch.float32 for v in _weights(out).values() if v.is_floating_point())


def test_gpu_options_without_a_gpu_are_clear_errors(tmp_path, capsys):
    root = _write_scene(str(tmp_path / "data"))
    if torch.cuda.is_available():
        pytest.skip("a GPU is present: see test_cuda_amp_fp16_trains")
    base = ["--data", root, "--out", str(tmp_path / "o"), "--steps", "1"] + COMMON
    assert train.main(base + ["--device", "cuda"]) == 1
    assert "--device cuda: no CUDA GPU is available" in capsys.readouterr().err
    assert train.main(base + ["--amp", "fp16"]) == 1
    assert "--amp fp16 needs a GPU (--device cuda)" in capsys.readouterr().err
    assert train.main(base + ["--device", "tpu"]) == 1
    assert "--device tpu: expected cpu, cuda or cuda:N" in capsys.readouterr().err


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU here: --device cuda and --amp fp16/bf16 "
                                                          "on a GPU are not tested (the CLI refuses them clearly)")
def test_cuda_amp_fp16_trains(tmp_path):
    root = _write_scene(str(tmp_path / "data"))
    for amp in ("fp16", "bf16"):
        out = str(tmp_path / amp)
        assert train.main(["--data", root, "--out", out, "--steps", "3", "--device", "cuda", "--amp", amp]
                          + COMMON) == 0
        ck = torch.load(os.path.join(out, "checkpoint.pt"))
        assert ck["scaler"] and all(v.dtype == torch.float32 for v in _weights(out).values()
                                    if v.is_floating_point())


def test_torchvision_efficientnet_b5_maps_bit_identically(tmp_path, capsys):
    import torchvision
    from mopt_export.backbone_weights import load_backbone_weights
    from mopt_export.model import PanopticTrackNet
    torch.manual_seed(0)
    tv = torchvision.models.efficientnet_b5()  # random weights: no download
    with torch.no_grad():
        for m in tv.modules():  # random BN statistics too, so that every tensor is distinct
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.normal_()
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.normal_()
    path = str(tmp_path / "efficientnet_b5.pth")
    torch.save(tv.state_dict(), path)
    model = PanopticTrackNet(ModelConfig(arch="b5", input_h=64, input_w=128))
    report = load_backbone_weights(model, path)
    log = capsys.readouterr().err
    src, own = tv.state_dict(), model.state_dict()
    pairs = [("features.0.0.weight", "backbone.conv_stem.weight"),
             ("features.1.0.block.0.0.weight", "backbone.blocks.0.0.conv_dw.weight"),
             ("features.1.0.block.2.0.weight", "backbone.blocks.0.0.conv_pw.weight"),
             ("features.2.0.block.0.0.weight", "backbone.blocks.1.0.conv_pw.weight"),
             ("features.2.0.block.1.0.weight", "backbone.blocks.1.0.conv_dw.weight"),
             ("features.2.0.block.3.0.weight", "backbone.blocks.1.0.conv_pwl.weight"),
             ("features.7.2.block.3.1.running_var", "backbone.blocks.6.2.bn3.running_var"),
             ("features.8.0.weight", "backbone.conv_head.weight"), ("features.8.1.bias", "backbone.bn2.bias")]
    for a, b in pairs:
        assert torch.equal(src[a], own[b]), (a, b)
    convs = [k for k in own if k.startswith("backbone.") and k.endswith(".weight") and own[k].dim() == 4]
    assert len(convs) == 1 + 3 * 2 + 36 * 3 + 1  # stem, 3 DS blocks (dw, pw), 36 MBConv (pw, dw, pwl), head
    tv_convs = [k for k in src if k.endswith(".weight") and src[k].dim() == 4 and ".fc" not in k]
    assert sorted(own[k].sum().item() for k in convs) == sorted(src[k].sum().item() for k in tv_convs)
    assert all(report["mapped"].count(k) == 1 for k in convs)
    # every backbone tensor came from the file; SE (4 tensors a block, 39 blocks) dropped and named
    assert set(report["mapped"]) == {k for k in own if k.startswith("backbone.")}
    assert len(report["dropped_se"]) == 39 * 4 and "features.1.0.block.1.fc1.weight" in report["dropped_se"]
    assert report["unmapped"] == ["classifier.1.weight", "classifier.1.bias"]
    assert "dropped 156 squeeze-excitation tensors" in log and "features.7.2.block.2.fc2.bias" in log
    assert "2 tensors not mapped: classifier.1.weight, classifier.1.bias" in log
    # the wrong arch is a clear error naming the file and what it holds
    with pytest.raises(ExportError, match=r"efficientnet_b5\.pth': holds torchvision efficientnet_b5 .* --arch is b0"):
        load_backbone_weights(PanopticTrackNet(ModelConfig(arch="b0", input_h=64, input_w=128)), path)
    root = _write_scene(str(tmp_path / "data"))
    assert train.main(["--data", root, "--out", str(tmp_path / "o"), "--steps", "1", "--backbone-weights", path]
                      + COMMON) == 1
    assert "--arch tiny has no ImageNet counterpart" in capsys.readouterr().err


def test_initial_weights(tmp_path):
    root = _write_scene(str(tmp_path / "data"))
    start = train.build_model(ModelConfig(arch="tiny", input_h=64, input_w=128), 5).state_dict()
    path = str(tmp_path / "start.pt")
    torch.save(start, path)
    out = str(tmp_path / "o")
    # lr 0: the run keeps the weights it was given (iABN statistics are re-estimated at the end)
    assert train.main(["--data", root, "--out", out, "--steps", "1", "--weights", path, "--lr", "0"] + COMMON) == 0
    w = _weights(out)
    assert all(torch.equal(w[k], start[k]) for k in start if "running" not in k and "num_batches" not in k)


def test_bad_data_is_a_clear_error(tmp_path, capsys):
    assert train.main(["--data", str(tmp_path), "--out", str(tmp_path / "o"), "--steps", "1"]) == 1
    assert "no <scene>/<variation>/frames/rgb/Camera_0 folders" in capsys.readouterr().err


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
    ds = _dataset(_write_scene(str(tmp_path)), photometric=0.2)
    plain = ds.make_sample(0, 0, None)["images"]
    same = ds.make_sample(0, 0, None, dict(PLAIN, photo=([1.0, 1.0, 1.0], 0.0)))["images"]
    assert torch.equal(plain, same)
    bright = ds.make_sample(0, 0, None, dict(PLAIN, photo=([10.0, 10.0, 10.0], 0.0)))["images"]
    # every pixel clipped to 255: (255 - mean) / std per channel; padding stays 0
    assert bright[0, 0, 10, 60].item() == pytest.approx((255 - 123.675) / 58.395, rel=1e-6)  # sky, 65 * 10
    assert bright[0, 0, 0, 0].item() == pytest.approx((200 - 123.675) / 58.395, rel=1e-6)  # void block, 20 * 10
    for i in range(20):
        gains, offset = ds[(i, 0)]["aug"]["photo"]
        assert all(0.8 * 0.9 - 1e-9 <= g <= 1.2 * 1.1 + 1e-9 for g in gains) and abs(offset) <= 8.0


def test_unreadable_frame_names_the_file(tmp_path):
    root = _write_scene(str(tmp_path))
    bad = os.path.join(root, "Scene01", "clone", "frames", "instanceSegmentation", "Camera_0", "instancegt_00002.png")
    with open(bad, "wb") as f:
        f.write(b"not a png")
    ds = _dataset(root)
    with pytest.raises(ExportError, match="instancegt_00002.png': cannot read"):
        ds.make_sample(0, 0, None)
