"""EfficientPS-style checkpoints load into the model."""
import os
import tempfile

import pytest
import torch

from mopt_export import model as M
from mopt_export.checkpoint import load_checkpoint, map_name
from mopt_export.config import ExportError, ModelConfig

IABN = ["weight", "bias", "running_mean", "running_var"]


def efficientps_keys(repeats, ds_stages=1):
    """Parameter names written from section 11's naming rules alone (regular 3x3 FPN convs as in EfficientPS)."""
    keys = ["backbone.conv_stem.weight"] + [f"backbone.bn1.{p}" for p in IABN]
    for s, n in enumerate(repeats):
        for b in range(n):
            pre = f"backbone.blocks.{s}.{b}."
            if s < ds_stages:
                keys += [pre + "conv_dw.weight"] + [pre + f"bn1.{p}" for p in IABN]
                keys += [pre + "conv_pw.weight"] + [pre + f"bn2.{p}" for p in IABN]
            else:
                for conv, bn in (("conv_pw", "bn1"), ("conv_dw", "bn2"), ("conv_pwl", "bn3")):
                    keys += [pre + f"{conv}.weight"] + [pre + f"{bn}.{p}" for p in IABN]
    keys += ["backbone.conv_head.weight"] + [f"backbone.bn2.{p}" for p in IABN]

    def conv_bn(pre):
        return [pre + "conv.weight"] + [pre + f"bn.{p}" for p in IABN]

    def sep(pre):
        return conv_bn(pre + "depthwise_conv.") + conv_bn(pre + "pointwise_conv.")

    for L in range(4):
        keys += conv_bn(f"neck.lateral_convs_top.{L}.") + conv_bn(f"neck.lateral_convs_bottom.{L}.")
        keys += conv_bn(f"neck.fpn_convs.{L}.")
    for i in range(2):
        for c in range(5):
            keys += sep(f"semantic_head.lateral_convs_ss.{i}.convs.{c}.")
        keys += conv_bn(f"semantic_head.lateral_convs_ss.{i}.conv.")
        for c in range(2):
            keys += sep(f"semantic_head.lateral_convs_ls.{i}.convs.{c}.")
            keys += sep(f"semantic_head.aligning_convs.{i}.convs.{c}.")
    keys += ["semantic_head.conv_logits.weight", "semantic_head.conv_logits.bias"]
    for m in ("rpn_conv", "rpn_cls", "rpn_reg"):
        keys += [f"rpn_head.{m}.weight", f"rpn_head.{m}.bias"]
    for m in ("shared_fcs.0", "shared_fcs.1", "fc_cls", "fc_reg"):
        keys += [f"bbox_head.{m}.weight", f"bbox_head.{m}.bias"]
    for c in range(4):
        keys += sep(f"mask_head.convs.{c}.")
    for m in ("upsample", "conv_logits"):
        keys += [f"mask_head.{m}.weight", f"mask_head.{m}.bias"]
    return keys


def test_b5_names_match_section_11():
    model = M.PanopticTrackNet(ModelConfig(arch="b5", input_h=64, input_w=128, fpn_conv="regular"))
    ours = {k for k in model.state_dict() if not k.startswith("track_head.")}
    theirs = efficientps_keys([3, 5, 5, 7, 7, 9, 3])
    assert len(theirs) == len(set(theirs))
    mapped = {map_name(k) for k in theirs}
    assert None not in mapped
    assert mapped == ours
    sd = model.state_dict()
    # Index semantics: lateral_convs_bottom.0 reads the stride-32 input (2048 ch), .3 the stride-4 one (40 ch).
    assert sd[map_name("neck.lateral_convs_bottom.0.conv.weight")].shape == (256, 2048, 1, 1)
    assert sd[map_name("neck.lateral_convs_bottom.3.conv.weight")].shape == (256, 40, 1, 1)
    assert sd[map_name("semantic_head.lateral_convs_ss.0.conv.conv.weight")].shape == (128, 1280, 1, 1)
    assert sd[map_name("bbox_head.shared_fcs.0.weight")].shape == (1024, 256 * 49)
    assert sd[map_name("bbox_head.fc_reg.weight")].shape == (16, 1024)
    assert sd[map_name("rpn_head.rpn_reg.weight")].shape == (12, 256, 1, 1)
    assert sd[map_name("mask_head.conv_logits.weight")].shape == (4, 256, 1, 1)
    assert map_name("backbone.blocks.0.0.se.conv_reduce.weight") is None


def _synthetic_checkpoint(src_model):
    """An mmdetection-style file: {'meta', 'state_dict'} with 'module.' prefixes, no tracking head,
    plus keys the model does not use."""
    sd = {("module." + k): v.clone() for k, v in src_model.state_dict().items() if not k.startswith("track_head.")}
    sd["module.backbone.bn1.num_batches_tracked"] = torch.tensor(7)
    sd["module.semantic_head.loss_weights"] = torch.ones(3)
    return {"meta": {"epoch": 1}, "state_dict": sd}


def test_loads_a_synthetic_efficientps_checkpoint(capsys):
    cfg = ModelConfig(arch="tiny", input_h=64, input_w=128, fpn_conv="regular")
    src = M.build_model(cfg, seed=11)
    dst = M.build_model(cfg, seed=12)
    track_before = dst.track_head.fc1.weight.clone()
    path = os.path.join(tempfile.mkdtemp(), "efficientps.pth")
    torch.save(_synthetic_checkpoint(src), path)
    report = load_checkpoint(dst, path)
    err = capsys.readouterr().err
    assert report["unused"] == ["semantic_head.loss_weights"]
    assert "track_head" in err and "random initialisation" in err
    assert all(k.startswith("track_head.") for k in report["missing"]) and len(report["missing"]) == 4
    s, d = src.state_dict(), dst.state_dict()
    for k in s:
        if not k.startswith("track_head."):
            assert torch.equal(s[k], d[k]), k
    assert torch.equal(dst.track_head.fc1.weight, track_before)
    x = torch.randn((1, 3, 64, 128), generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        a, b = src.eval()(x), dst.eval()(x)
    for name in ("semantic_logits", "fpn.p4", "det_boxes", "det_scores", "mask_logits"):
        assert torch.equal(a[name], b[name]), name


def test_checkpoint_errors_are_clear():
    cfg = ModelConfig(arch="tiny", input_h=64, input_w=128, fpn_conv="regular")
    ckpt = _synthetic_checkpoint(M.build_model(cfg, seed=1))
    sep = M.build_model(ModelConfig(arch="tiny", input_h=64, input_w=128, fpn_conv="separable"), seed=1)
    with pytest.raises(ExportError, match="--fpn-conv"):
        load_checkpoint(sep, ckpt)
    partial = {"state_dict": {k: v for k, v in ckpt["state_dict"].items() if "mask_head" not in k}}
    with pytest.raises(ExportError, match=r"missing from the checkpoint, e\.g\. mask_head\."):
        load_checkpoint(M.build_model(cfg, seed=1), partial)
    with pytest.raises(ExportError, match="not a state dict"):
        load_checkpoint(M.build_model(cfg, seed=1), {"state_dict": {"a": 1}})
    bad = os.path.join(tempfile.mkdtemp(), "bad.pt")
    with open(bad, "wb") as f:
        f.write(b"not a checkpoint")
    with pytest.raises(ExportError, match="bad.pt: cannot read checkpoint"):
        load_checkpoint(M.build_model(cfg, seed=1), bad)


@pytest.mark.parametrize("classes", ["vkitti2", "semantickitti"])
def test_own_state_dict_round_trip(classes):
    # semantickitti: LiDAR graphs have the semantic head's stride-2 branch, which must load too.
    cfg = ModelConfig(arch="tiny", classes=classes, input_h=64, input_w=128)
    src = M.build_model(cfg, seed=4)
    path = os.path.join(tempfile.mkdtemp(), "sd.pt")
    torch.save(src.state_dict(), path)
    dst = M.build_model(cfg, seed=5, weights=path)
    for k, v in src.state_dict().items():
        assert torch.equal(v, dst.state_dict()[k]), k
