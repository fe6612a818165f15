"""LiDAR data: the range projection on hand-computed points (closest wins, ties, fov edges, the azimuth seam),
the SemanticKITTI class map, instance targets, crops, clear errors, and a 2-step training run that exports."""
import math
import os

import numpy as np
import pytest
import torch

from mopt_export import lidar_data as L
from mopt_export import train
from mopt_export.config import LIDAR_MEAN, LIDAR_STD, ExportError, ModelConfig
from mopt_export.datasets import SemanticKittiDataset
from mopt_export.reader import read_graph

H, W = 64, 2048
FOV_UP, FOV_DOWN = math.radians(3.0), math.radians(-25.0)


def pt(x, y, z, rem=0.5):
    return [x, y, z, rem]


def proj(points):
    return L.project(np.array(points, dtype=np.float32), H, W)


def where(index, i):
    r, c = np.nonzero(index == i)
    return (int(r[0]), int(c[0])) if r.size else None


def test_projection_hand_computed_pixels():
    pts = [pt(1, 0, 0), pt(0, 1, 0), pt(0, -1, 0), pt(-5, 1e-3, 0), pt(-5, -1e-3, 0)]
    chans, index = proj(pts)
    # pitch 0: v = (1 - 25/28) * 64 = 6.86 -> row 6. yaw = -atan2(y, x): u = 0.5 (yaw / pi + 1) * 2048.
    assert where(index, 0) == (6, 1024)   # yaw -0 -> u = 1024
    assert where(index, 1) == (6, 512)    # y = +1: yaw = -pi/2 -> 512
    assert where(index, 2) == (6, 1536)   # y = -1: yaw = +pi/2 -> 1536
    assert where(index, 3) == (6, 0)      # behind, slightly left: yaw = -pi + 2e-4 -> u = 0.07
    assert where(index, 4) == (6, 2047)   # behind, slightly right: u = 2047.93
    np.testing.assert_array_equal(chans[:, 6, 512], np.float32([1, 0, 1, 0, 0.5]))
    assert (index >= 0).sum() == 5 and np.all(chans[:, index < 0] == 0)


def test_projection_azimuth_seam_signed_zero():
    # (-1, +0, 0): atan2(+0, -1) = +pi, yaw = -pi, u = 0 -> col 0; (-1, -0, 0): yaw = +pi, u = W -> clamped 2047.
    chans, index = proj([pt(-1, 0.0, 0), pt(-1, -0.0, 0)])
    assert where(index, 0) == (6, 0) and where(index, 1) == (6, 2047)
    assert np.signbit(chans[2, 6, 2047]) and not np.signbit(chans[2, 6, 0])


def test_projection_fov_edges_and_clamping():
    up, down = math.radians(3.0), math.radians(-25.0)
    pts = [pt(math.cos(up), 0, math.sin(up)), pt(math.cos(down), 0, math.sin(down)),
           pt(1, 1, 10), pt(1, -1, -10), pt(0, 0, 0), pt(0, 0, 2)]
    _, index = proj(pts)
    assert where(index, 0) == (0, 1024)     # pitch +3 deg: v = 0 -> row 0
    assert where(index, 1) == (63, 1024)    # pitch -25 deg: v = 64 -> clamped to row 63
    assert where(index, 2) == (0, 768)      # pitch +81.9 deg: clamped to row 0; yaw -pi/4 -> col 768
    assert where(index, 3) == (63, 1280)    # pitch -81.9 deg: clamped to row 63; yaw +pi/4 -> col 1280
    assert where(index, 4) is None          # r == 0: not projected
    assert where(index, 5) is None          # straight up (x = y = 0: col 1024), clamped to row 0, r 2 > r 1
    assert (index >= 0).sum() == 4


def test_projection_rows_hand_computed():
    # pitch p -> v = (1 - (p + 25) / 28) * 64: p = -10 -> 29.71 (row 29); p = -24.9 -> 63.77 (row 63); p = 2.9 ->
    # 0.23 (row 0); p = -11.25 -> exactly 32.0 in exact arithmetic (row 31 or 32 by rounding: not tested).
    for p, row in ((-10.0, 29), (-24.9, 63), (2.9, 0), (-0.5, 8)):
        a = math.radians(p)
        _, index = proj([pt(10 * math.cos(a), 0, 10 * math.sin(a))])
        assert where(index, 0) == (row, 1024), p


def test_closest_point_wins_and_ties_go_to_the_larger_index():
    pts = [pt(2, 0, 0, 0.1), pt(1, 0, 0, 0.2), pt(3, 0, 0, 0.3),    # same pixel: r 1 (index 1) wins
           pt(0, 5, 0, 0.4), pt(0, 5, 0, 0.6), pt(0, 6, 0, 0.7)]    # tie at r 5: index 4 wins over 3
    chans, index = proj(pts)
    assert index[6, 1024] == 1 and chans[4, 6, 1024] == np.float32(0.2) and chans[0, 6, 1024] == 1.0
    assert index[6, 512] == 4 and chans[4, 6, 512] == np.float32(0.6)
    # the same points in reverse order: the closest still wins; the tie goes to the (new) larger index
    chans, index = proj(pts[::-1])
    assert index[6, 1024] == 4 and index[6, 512] == 2 and chans[4, 6, 512] == np.float32(0.4)


def test_channels_and_normalisation():
    x, y, z = np.float32(3.1), np.float32(-4.2), np.float32(-1.3)
    chans, index = proj([pt(x, y, z, 0.25)])
    r64 = math.sqrt(float(x) ** 2 + float(y) ** 2 + float(z) ** 2)
    pitch = math.asin(float(z) / r64)
    row = int(math.floor((1 - (pitch - FOV_DOWN) / (FOV_UP - FOV_DOWN)) * H))
    col = int(math.floor(0.5 * (-math.atan2(float(y), float(x)) / math.pi + 1) * W))
    assert index[row, col] == 0
    np.testing.assert_array_equal(chans[:, row, col], np.float32([r64, x, y, z, 0.25]))
    n = L.normalise_range(chans, index)
    want = (chans[:, row, col] - np.float32(LIDAR_MEAN)) / np.float32(LIDAR_STD)
    np.testing.assert_allclose(n[:, row, col], want, rtol=1e-6)
    assert np.count_nonzero(n) == np.count_nonzero(n[:, row, col])


def test_class_map():
    raw = np.array([40, 60, 44, 48, 49, 50, 51, 70, 71, 72, 80, 81, 10, 252, 11, 15, 18, 258, 13, 16, 20, 256, 257,
                    259, 30, 254, 31, 253, 32, 255, 0, 1, 52, 99, 12345, (7 << 16) | 10])
    want = [0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 11, 12, 13, 14, 14, 15, 15, 15, 15, 15, 15, 16, 16, 17, 17,
            18, 18, 255, 255, 255, 255, 255, 11]
    assert L.map_classes(raw).tolist() == want


def ray(row, col, r, h=H, w=W):
    """A point at distance r through the centre of pixel (row, col)."""
    pitch = FOV_DOWN + (1 - (row + 0.5) / h) * (FOV_UP - FOV_DOWN)
    yaw = (2 * (col + 0.5) / w - 1) * math.pi
    return [r * math.cos(pitch) * math.cos(-yaw), r * math.cos(pitch) * math.sin(-yaw), r * math.sin(pitch)]


def _write(seq, n, pts, labels):
    os.makedirs(os.path.join(seq, "velodyne"), exist_ok=True)
    os.makedirs(os.path.join(seq, "labels"), exist_ok=True)
    np.asarray(pts, dtype="<f4").tofile(os.path.join(seq, "velodyne", f"{n:06d}.bin"))
    np.asarray(labels, dtype="<u4").tofile(os.path.join(seq, "labels", f"{n:06d}.label"))


def _hand_sequence(root, w=256):
    """Scan 0: a car (raw 10, instance 3) on rows 20..23 x cols 100..119, a moving car (252, instance 3: the same
    track) on rows 30..31 x cols 10..13, a person (30, instance 3: another track) at rows 40..44 x col 200, a car
    pixel with instance 0 (no instance), road with an instance id (stuff: none), an unlabelled (0) point.
    Scan 1: the car only, moved to cols 240..255 (the image edge)."""
    seq = os.path.join(root, "sequences", "00")
    pts, lab = [], []
    for rr in range(20, 24):
        for cc in range(100, 120):
            pts.append(ray(rr, cc, 10, w=w) + [0.3]); lab.append((3 << 16) | 10)
    for rr in range(30, 32):
        for cc in range(10, 14):
            pts.append(ray(rr, cc, 10, w=w) + [0.3]); lab.append((3 << 16) | 252)
    for rr in range(40, 45):
        pts.append(ray(rr, 200, 8, w=w) + [0.3]); lab.append((3 << 16) | 30)
    pts.append(ray(50, 50, 8, w=w) + [0.1]); lab.append(10)
    pts.append(ray(60, 60, 8, w=w) + [0.1]); lab.append((5 << 16) | 40)
    pts.append(ray(61, 61, 8, w=w) + [0.1]); lab.append(0)
    _write(seq, 0, pts, lab)
    pts, lab = [], []
    for rr in range(20, 24):
        for cc in range(240, 256):
            pts.append(ray(rr, cc, 10, w=w) + [0.3]); lab.append((3 << 16) | 10)
    _write(seq, 1, pts, lab)
    _write(seq, 2, pts, lab)
    return root


def _lidar(root, **kw):
    cfg = ModelConfig(arch="tiny", classes="semantickitti", input_h=64, input_w=256)
    return SemanticKittiDataset(root, cfg, **kw)


def test_instance_targets(tmp_path):
    ds = _lidar(_hand_sequence(str(tmp_path)))
    assert len(ds) == 1 and ds.sequences[0]["frames"].tolist() == [0, 1, 2]
    s = ds.make_sample(0, 0, None)
    sem, t = s["semantic"][0], s["targets"][0]
    assert s["images"].dtype == torch.float32 and s["images"].shape == (3, 5, 64, 256)
    assert sem[21, 105] == 11 and sem[50, 50] == 11 and sem[60, 60] == 0 and sem[61, 61] == 255
    assert sem[0, 0] == 255  # empty
    # car pixels of instance 3 (raw 10 and 252: both MOPT car) are one track; the person (instance 3) another;
    # the car point with instance 0 keeps its class but is in no instance
    order = torch.argsort(t["boxes"][:, 1])
    boxes, labels, tracks = t["boxes"][order], t["labels"][order], t["track_ids"][order]
    assert labels.tolist() == [12 - 11, 17 - 11]  # car = thing 1, person = thing 6 (1-based)
    assert tracks.tolist() == [(11 << 16) | 3, (16 << 16) | 3]  # (class, instance) keys
    assert boxes.tolist() == [[10.0, 20.0, 120.0, 32.0], [200.0, 40.0, 201.0, 45.0]]
    m = t["masks"][order]
    assert m.dtype == torch.uint8 and int(m[0].sum()) == 80 + 8 and int(m[1].sum()) == 5
    assert not m[:, 50, 50].any()
    t1 = s["targets"][1]
    assert t1["track_ids"].tolist() == [tracks[0].item()] and t1["boxes"].tolist() == [[240.0, 20.0, 256.0, 24.0]]


def test_crop_clips_and_drops_instances(tmp_path):
    ds = _lidar(_hand_sequence(str(tmp_path)), crop_w=96)
    full = ds.make_sample(0, 0, None)
    s = ds.make_sample(0, 0, None, dict(x0=110, crop_w=96))
    images, sem, targets = s["images"], s["semantic"], s["targets"]
    assert images.shape == (3, 5, 64, 96) and sem.shape == (3, 64, 96) and sem.dtype == torch.int64
    assert torch.equal(sem[0], full["semantic"][0, :, 110:206])
    assert torch.equal(images[0], full["images"][0, :, :, 110:206])
    t0 = targets[0]
    order = torch.argsort(t0["boxes"][:, 0])
    # car (cols 10..119) clipped to 110..119 -> 0..10, its rows 30..31 part (cols 10..13) is outside the crop
    assert t0["boxes"][order].tolist() == [[0.0, 20.0, 10.0, 24.0], [90.0, 40.0, 91.0, 45.0]]
    assert t0["masks"].shape == (2, 64, 96)
    assert targets[1]["boxes"].shape == (0, 4) and targets[1]["masks"].shape == (0, 64, 96)  # moved out
    # a crop width that is not a multiple of 32 is zero-padded like the runtime's input
    s = ds.make_sample(0, 0, None, dict(x0=0, crop_w=100))
    assert s["images"].shape == (3, 5, 64, 128) and s["semantic"].shape == (3, 64, 100)
    assert s["images"][..., 100:].abs().sum() == 0
    draws = [ds[(e, 0)]["aug"]["x0"] for e in range(20)]
    assert all(0 <= x0 <= 256 - 96 for x0 in draws) and len(set(draws)) > 1
    assert draws == [ds[(e, 0)]["aug"]["x0"] for e in range(20)]


def test_poses_in_the_velodyne_frame(tmp_path):
    root = _hand_sequence(str(tmp_path))
    seq = os.path.join(root, "sequences", "00")
    tr = np.array([[0, -1, 0, 0.1], [0, 0, -1, 0.2], [1, 0, 0, 0.3]], dtype=np.float64)
    with open(os.path.join(seq, "calib.txt"), "w") as f:
        f.write("P0: " + " ".join(["0"] * 12) + "\nTr: " + " ".join(map(str, tr.flatten())) + "\n")
    poses = [np.hstack([np.eye(3), [[0], [0], [k * 1.5]]]) for k in range(3)]  # camera moves along its z
    with open(os.path.join(seq, "poses.txt"), "w") as f:
        for p in poses:
            f.write(" ".join(map(str, p.flatten())) + "\n")
    s = _lidar(root).make_sample(0, 0, None)
    # camera z is velodyne x: scan 2 is 3 m ahead along the velodyne x axis
    np.testing.assert_allclose(s["poses"][2].numpy()[:3, 3], [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(s["poses"][2].numpy()[:3, :3], np.eye(3), atol=1e-12)
    with open(os.path.join(seq, "poses.txt"), "w") as f:
        f.write("1 2 3\n")
    with pytest.raises(ExportError, match=r"poses\.txt' line 1: a pose needs 12 numbers"):
        _lidar(root).make_sample(0, 0, None)


def test_clear_errors_name_the_file(tmp_path):
    seq = str(tmp_path / "s")

    def first_sample():
        return _lidar(seq, t_w=1).make_sample(0, 0, None)
    _write(seq, 0, [[1, 0, 0, 0.5]], [10])
    with open(os.path.join(seq, "velodyne", "000000.bin"), "ab") as f:
        f.write(b"\0" * 4)
    with pytest.raises(ExportError, match=r"000000\.bin.*20 bytes is not a multiple of 16"):
        first_sample()
    _write(seq, 0, [[1, 0, 0, 0.5], [2, 0, 0, 0.5]], [10])
    with pytest.raises(ExportError, match=r"000000\.label.*1 labels for 2 points"):
        first_sample()
    _write(seq, 0, [[1, 0, 0, 0.5], [np.nan, 0, 0, 0.5]], [10, 10])
    with pytest.raises(ExportError, match=r"000000\.bin.*point 1 has non-finite"):
        first_sample()
    os.remove(os.path.join(seq, "labels", "000000.label"))
    with pytest.raises(ExportError, match=r"000000\.label.*missing"):
        first_sample()
    with pytest.raises(ExportError, match="SemanticKITTI layout"):
        L.find_sequences(str(tmp_path / "nothing"))


def test_lidar_anchor_defaults_and_coverage():
    cam = ModelConfig(arch="tiny", classes="vkitti2")
    lid = ModelConfig(arch="tiny", classes="semantickitti", input_h=64, input_w=2048)
    assert cam.anchor_sizes == (32, 64, 128, 256) and cam.anchor_ratios == (0.5, 1.0, 2.0)
    assert lid.anchor_sizes == (16, 32, 64, 128) and lid.anchor_ratios == (0.125, 0.25, 0.5, 1.0, 2.0)
    # a side-on car at 10 m (~24 x 171 px) and at 30 m (~7 x 47): the LiDAR anchors fit, the camera ones do not
    boxes = torch.tensor([[0, 0, 171.0, 24.0], [0, 0, 47.0, 7.0]])
    assert L.best_anchor_iou(boxes, lid.anchor_sizes, lid.anchor_ratios).min() > 0.8
    assert L.best_anchor_iou(boxes, cam.anchor_sizes, cam.anchor_ratios).max() < 0.4
    with pytest.raises(ExportError, match="anchor sizes"):
        ModelConfig(arch="tiny", anchor_sizes=(16, 32))


def test_two_step_training_run_exports_a_graph(tmp_path):
    from mopt_export.__main__ import main as export_main
    data = L.write_toy_sequences(str(tmp_path / "data"), sequences=1, frames=4, w=512)
    out = str(tmp_path / "out")
    assert train.main(["--data", data, "--out", out, "--classes", "semantickitti", "--size", "512x64",
                       "--crop-w", "256", "--steps", "2", "--calib-batches", "1", "--threads", "1",
                       "--track-jitter", "1", "--balance", "0.5"]) == 0
    sd = torch.load(os.path.join(out, "weights.pt"))
    assert sd["rpn_head.rpn_cls.weight"].shape[0] == 5  # 5 anchor ratios
    import json
    log = [json.loads(x) for x in open(os.path.join(out, "train_log.jsonl"))]
    assert len(log) == 2 and all(0 <= r["batch"][0]["aug"]["x0"] <= 256 for r in log)
    graph = str(tmp_path / "lidar.mopt")
    assert export_main(["--arch", "tiny", "--classes", "semantickitti", "--size", "512x64", "--weights",
                        os.path.join(out, "weights.pt"), "--out", graph]) == 0
    g = read_graph(graph)
    assert g["inputs"][0]["projection"] == dict(height=64, width=512, fov_up_deg=3.0, fov_down_deg=-25.0)
    ap = [n for n in g["nodes"] if n["op"] == "AnchorProposals"][0]["attrs"]
    assert ap["anchor_sizes"] == [16.0, 32.0, 64.0, 128.0] and ap["ratios"] == [0.125, 0.25, 0.5, 1.0, 2.0]


def test_crop_w_is_lidar_only(tmp_path, capsys):
    assert train.main(["--data", str(tmp_path), "--out", str(tmp_path / "o"), "--crop-w", "64"]) == 1
    assert "--crop-w is for LiDAR" in capsys.readouterr().err
