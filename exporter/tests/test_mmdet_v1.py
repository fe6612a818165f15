"""EfficientPS's (mmdetection v1) instance-head procedure on hand-computed cases, and the CLI that exports it."""
import os
import subprocess
import sys

import pytest
import torch

from mopt_export import mmdet_v1, reader


def test_base_anchors_are_mmdet_v1s():
    # stride 4, size 32: centre 1.5; ratio 1 gives 1.5 -/+ 15.5; ratio 0.5 gives w 45.25, h 22.63, rounded.
    got = mmdet_v1.base_anchors(4, 32.0, (0.5, 1.0, 2.0))
    assert got.tolist() == [[-21, -9, 24, 12], [-14, -14, 17, 17], [-9, -21, 12, 24]]
    assert mmdet_v1.base_anchors(32, 256.0, (1.0,)).tolist() == [[-112, -112, 143, 143]]


def test_grid_anchors_are_y_x_anchor_ordered():
    base = mmdet_v1.base_anchors(8, 64.0, (0.5, 1.0, 2.0))
    got = mmdet_v1.grid_anchors(base, 2, 3, 8)
    assert got.shape == (18, 4)
    # index (y * W + x) * A + a: y 1, x 2, a 1 is base[1] moved by (16, 8).
    assert got[(1 * 3 + 2) * 3 + 1].tolist() == (base[1] + torch.tensor([16.0, 8, 16, 8])).tolist()


def test_delta2bbox_uses_plus_one_widths_and_clips_to_w_minus_1():
    box = torch.tensor([[10.0, 20, 29, 59]])  # w 20, h 40 (+1), centre (19.5, 39.5)
    ident = mmdet_v1.delta2bbox(box, torch.zeros(1, 4), (1, 1, 1, 1), 100, 100)
    assert ident.tolist() == [[10, 20, 29, 59]]
    # dx 0.1 moves the centre 2 px; dw ln 2 doubles the width to 40: x1 = 21.5 - 20 + 0.5, x2 = 21.5 + 20 - 0.5.
    d = torch.tensor([[0.1, 0.0, 0.6931471805599453, 0.0]])
    assert mmdet_v1.delta2bbox(box, d, (1, 1, 1, 1), 100, 100)[0, [0, 2]].tolist() == pytest.approx([2.0, 41.0])
    # image width 35: x2 clipped to 34 (W - 1), not 35.
    assert mmdet_v1.delta2bbox(box, d, (1, 1, 1, 1), 100, 35)[0, 2].item() == 34.0
    # stds scale the deltas: 1.0 * 0.1 = the dx above.
    assert mmdet_v1.delta2bbox(box, torch.tensor([[1.0, 0, 0, 0]]), (0.1, 0.1, 0.2, 0.2), 100, 100)[0, 0].item() == \
        pytest.approx(12.0)


def test_iou_and_nms_use_plus_one_areas_and_suppress_only_above():
    a = torch.tensor([[0.0, 0, 9, 9]])
    assert mmdet_v1.iou_plus_one(a, torch.tensor([[5.0, 0, 14, 9]])).item() == pytest.approx(50 / 150)
    # IoU exactly 0.5 (100 of 100 + 200 - 100): kept at threshold 0.5, suppressed below it.
    boxes = torch.tensor([[0.0, 0, 9, 9], [0.0, 0, 9, 19]])
    assert mmdet_v1.nms_sorted(boxes, 0.5, 10).tolist() == [0, 1]
    assert mmdet_v1.nms_sorted(boxes, 0.49, 10).tolist() == [0]
    assert mmdet_v1.nms_sorted(boxes, 0.5, 1).tolist() == [0]


def test_rank_breaks_ties_by_index():
    assert mmdet_v1.rank(torch.tensor([0.5, 0.9, 0.5, 0.9]), torch.tensor([3, 2, 1, 0])).tolist() == [3, 1, 2, 0]


def test_legacy_roi_align_ends_at_x2_plus_1_without_the_half_pixel_shift():
    # A ramp f(y, x) = x at stride 4. Box [0, 0, 27, 27]: level floor(log2(28 / 56)) = -1 -> 0; roi 0 .. 28 / 4 = 7,
    # bins of 1 px, samples at +0.25 and +0.75: bin j averages to j + 0.5. (torchvision's aligned=False would end at
    # 27 / 4 and aligned=True start at -0.5.)
    feat = torch.arange(16.0).repeat(16, 1).reshape(1, 1, 16, 16)
    feats = [feat, feat[:, :, :8, :8], feat[:, :, :4, :4], feat[:, :, :2, :2]]
    out = mmdet_v1.legacy_roi_align(torch.tensor([[0.0, 0, 27, 27]]), feats, 7, (4, 8, 16, 32))
    assert out[0, 0, 3].tolist() == pytest.approx([j + 0.5 for j in range(7)])
    # 112 px wide (+1): log2(112 / 56) = 1 -> stride 8; the ramp there is x too, the box 0 .. 112 / 8 = 14.
    feats8 = [torch.zeros(1, 1, 16, 16), torch.arange(16.0).repeat(16, 1).reshape(1, 1, 16, 16)] + feats[2:]
    out = mmdet_v1.legacy_roi_align(torch.tensor([[0.0, 0, 111, 111]]), feats8, 7, (4, 8, 16, 32))
    assert out[0, 0, 0].tolist() == pytest.approx([2 * j + 1.0 for j in range(7)])


def test_detections_are_per_class_nms_then_top_k():
    # Two proposals, classes background + 2. Proposal 0 is class 1 (p 0.8 after softmax), proposal 1 class 2.
    props = torch.tensor([[0.0, 0, 19, 19], [0.0, 0, 19, 19]])
    logits = torch.log(torch.tensor([[0.1, 0.8, 0.1], [0.1, 0.3, 0.6]]))
    boxes, scores, labels = mmdet_v1.detections(logits, torch.zeros(2, 12), props, (10, 10, 5, 5), 0.5, 0.5, 100,
                                                50, 50)
    # Same box in two classes: NMS is per class, so both stay; ordered by score.
    assert labels.tolist() == [0, 1]
    assert scores.tolist() == pytest.approx([0.8, 0.6])
    assert boxes.tolist() == [[0, 0, 19, 19], [0, 0, 19, 19]]
    assert mmdet_v1.detections(logits, torch.zeros(2, 12), props, (10, 10, 5, 5), 0.5, 0.5, 1, 50, 50)[2].tolist() \
        == [0]


def test_cli_exports_an_efficientps_checkpoint_with_its_conventions(tmp_path):
    here = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.path.join(here, ".."))
    ckpt, graph = tmp_path / "efficientps.pt", tmp_path / "g.mopt"
    model = ["--arch", "tiny", "--size", "64x32", "--random-seed", "1"]
    subprocess.run([sys.executable, os.path.join(here, "tools", "efficientps_checkpoint.py"), str(ckpt)] + model,
                   check=True, env=env)
    sd = torch.load(ckpt)["state_dict"]
    assert all(k.startswith("module.") for k in sd) and not any("track_head" in k for k in sd)
    r = subprocess.run([sys.executable, "-m", "mopt_export"] + model + ["--weights", str(ckpt), "--conventions",
                       "efficientps", "--out", str(graph)], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "no weights for track_head" in r.stderr
    g = reader.read_graph(str(graph))
    conv = {n["op"]: n["attrs"]["convention"] for n in g["nodes"]
            if n["op"] in ("AnchorProposals", "MultiLevelRoIAlign", "DetectionOutput")}
    assert conv == {"AnchorProposals": "LegacyPlusOne", "MultiLevelRoIAlign": "LegacyPlusOne",
                    "DetectionOutput": "LegacyPlusOne"}
    assert g["inputs"][0]["mean"] == pytest.approx([106.433, 116.617, 119.559])
    assert g["inputs"][0]["std"] == pytest.approx([65.496, 67.6, 74.123])
    bad = subprocess.run([sys.executable, "-m", "mopt_export"] + model + ["--conventions", "mmdet", "--out",
                         str(graph)], env=env, capture_output=True, text=True)
    assert bad.returncode != 0 and "efficientps" in bad.stderr
