"""ImageNet initialisation: torchvision's EfficientNet-B0..B7 state dicts onto mopt's backbone.

torchvision names (0.14, `torchvision.models.efficientnet_bN().state_dict()`):
  features.0.0 / features.0.1               stem conv / BN           -> backbone.conv_stem / backbone.bn1
  features.S.J.block.*  (S = 1..7, stage S-1, block J):
    expand ratio 1 (stage 0, our DSBlock):  block.0 dw conv+BN, block.1 SE, block.2 project conv+BN
                                            -> conv_dw/bn1, (dropped), conv_pw/bn2
    expand ratio 6 (our IRBlock):           block.0 expand, block.1 dw, block.2 SE, block.3 project
                                            -> conv_pw/bn1, conv_dw/bn2, (dropped), conv_pwl/bn3
  features.8.0 / features.8.1               head conv / BN           -> backbone.conv_head / backbone.bn2
  classifier.*                              ImageNet classifier      -> not mapped (listed)

The squeeze-excitation blocks are dropped (the functional change EfficientPS makes), and the report says so.
What else changes (as in EfficientPS): SiLU becomes iABN's leaky ReLU, torchvision's symmetric padding becomes
TF "same" padding at stride 2, BN eps is the backbone's 1e-3 (torchvision: 1e-5 for B0-B4), and iABN scales by
|gamma| + eps, so a negative gamma acts as its magnitude (the report counts them). Fine-tuning absorbs these.
"""
import re
import sys

import torch

from .config import BACKBONE_VARIANTS, ExportError, scaled_stages

_BN_FIELDS = ("weight", "bias", "running_mean", "running_var")
_BLOCK_RE = re.compile(r"features\.(\d+)\.(\d+)\.block\.(\d+)\.(.+)$")
# Sub-layer index in torchvision's MBConv -> our module name, per block kind ('ds': expand ratio 1).
_BLOCK_LAYERS = {
    "ds": {0: ("conv_dw", "bn1"), 2: ("conv_pw", "bn2")},
    "ir": {0: ("conv_pw", "bn1"), 1: ("conv_dw", "bn2"), 3: ("conv_pwl", "bn3")},
}
_SE_INDEX = {"ds": 1, "ir": 2}


def _read_state_dict(path):
    try:
        obj = torch.load(path, map_location="cpu")
    except Exception as e:  # torch raises several types for corrupt files
        raise ExportError(f"'{path}': cannot read --backbone-weights: {e}") from None
    if isinstance(obj, torch.nn.Module):
        obj = obj.state_dict()
    if isinstance(obj, dict) and isinstance(obj.get("state_dict"), dict):
        obj = obj["state_dict"]
    if not isinstance(obj, dict) or not obj or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ExportError(f"'{path}': not a state dict (a dict of tensors, e.g. "
                          f"torchvision.models.efficientnet_b5().state_dict())")
    if "features.0.0.weight" not in obj:
        raise ExportError(f"'{path}': no 'features.0.0.weight': not a torchvision EfficientNet state dict")
    return obj


def _variant_of(src):
    """The torchvision variant whose stem width and block count the state dict has (None if none)."""
    stem = src["features.0.0.weight"].shape[0]
    blocks = {(int(m.group(1)), int(m.group(2))) for m in map(_BLOCK_RE.match, src) if m}
    for name, (w, d) in BACKBONE_VARIANTS.items():
        if name == "tiny":
            continue
        st, stages, _ = scaled_stages(w, d)
        if st == stem and sum(s.repeats for s in stages) == len(blocks):
            return name
    return None


def map_torchvision_name(key, kinds):
    """Our backbone parameter name for a torchvision EfficientNet key, 'SE' for squeeze-excitation tensors,
    or None. kinds[s] is the block kind ('ds'/'ir') of our stage s; the head is features.<len(kinds) + 1>."""
    head = len(kinds) + 1
    m = re.match(r"features\.(\d+)\.([01])\.(.+)$", key)
    if m and int(m.group(1)) in (0, head):
        conv, bn = ("conv_stem", "bn1") if m.group(1) == "0" else ("conv_head", "bn2")
        if m.group(2) == "0" and m.group(3) == "weight":
            return f"backbone.{conv}.weight"
        if m.group(2) == "1" and m.group(3) in _BN_FIELDS:
            return f"backbone.{bn}.{m.group(3)}"
        return None
    m = _BLOCK_RE.match(key)
    if not m:
        return None
    stage, block, layer, rest = int(m.group(1)) - 1, int(m.group(2)), int(m.group(3)), m.group(4)
    if not 0 <= stage < len(kinds):
        return None
    kind = kinds[stage]
    if layer == _SE_INDEX[kind] and rest.split(".")[0] in ("fc1", "fc2"):
        return "SE"
    if layer not in _BLOCK_LAYERS[kind]:
        return None
    conv, bn = _BLOCK_LAYERS[kind][layer]
    if rest == "0.weight":
        return f"backbone.blocks.{stage}.{block}.{conv}.weight"
    sub, _, field = rest.partition(".")
    if sub == "1" and field in _BN_FIELDS:
        return f"backbone.blocks.{stage}.{block}.{bn}.{field}"
    return None


def load_backbone_weights(model, path, log="stderr"):
    """Copies every conv and BN tensor of a torchvision EfficientNet state dict (file `path`) onto
    model.backbone (model: PanopticTrackNet). Returns the report dict(mapped, dropped_se, unmapped,
    skipped_stem, negative_gammas, variant) and prints it to `log` (None: silent)."""
    if log == "stderr":
        log = sys.stderr  # looked up at call time (tests capture it)
    cfg = model.cfg
    if cfg.arch == "tiny":
        raise ExportError(f"'{path}': --backbone-weights needs a torchvision EfficientNet arch (b0..b7); "
                          f"--arch tiny has no ImageNet counterpart")
    src = _read_state_dict(path)
    variant = _variant_of(src)
    if variant != cfg.arch:
        raise ExportError(f"'{path}': holds torchvision efficientnet_{variant or '?'} "
                          f"(stem {src['features.0.0.weight'].shape[0]} channels), but --arch is {cfg.arch}: "
                          f"use the efficientnet_{cfg.arch} weights or --arch {variant}")
    _, stages, _ = scaled_stages(*BACKBONE_VARIANTS[cfg.arch])
    kinds = [s.block for s in stages]
    own = model.state_dict()
    mapped, dropped_se, unmapped, skipped_stem = {}, [], [], []
    for key, value in src.items():
        if key.endswith("num_batches_tracked"):
            continue  # a counter, no weights
        name = map_torchvision_name(key, kinds)
        if name == "SE":
            dropped_se.append(key)
            continue
        if name is None or name not in own:
            unmapped.append(key)
            continue
        if tuple(own[name].shape) != tuple(value.shape):
            if name == "backbone.conv_stem.weight" and own[name].shape[0] == value.shape[0]:
                skipped_stem.append(key)  # e.g. 5 LiDAR channels against RGB: the stem keeps its init
                continue
            raise ExportError(f"'{path}': '{key}' has shape {list(value.shape)}, mopt's '{name}' expects "
                              f"{list(own[name].shape)}")
        mapped[name] = value.to(own[name].dtype)
    missing = [k for k in own if k.startswith("backbone.") and k not in mapped
               and not (skipped_stem and k == "backbone.conv_stem.weight")]
    if missing:
        raise ExportError(f"'{path}': {len(missing)} backbone tensors have no torchvision counterpart, e.g. "
                          f"{', '.join(missing[:5])}")
    negative = sum(1 for k, v in mapped.items() if k.endswith(".weight") and v.dim() == 1 and (v < 0).any())
    with torch.no_grad():
        for name, value in mapped.items():
            own[name].copy_(value)
    report = dict(variant=variant, mapped=sorted(mapped), dropped_se=dropped_se, unmapped=unmapped,
                  skipped_stem=skipped_stem, negative_gammas=negative)
    if log is not None:
        print(f"backbone-weights: '{path}' (torchvision efficientnet_{variant}): {len(mapped)} conv/BN tensors "
              f"mapped onto the backbone", file=log)
        print(f"backbone-weights: dropped {len(dropped_se)} squeeze-excitation tensors (SE removed, as in "
              f"EfficientPS): {', '.join(dropped_se)}", file=log)
        print(f"backbone-weights: {len(unmapped)} tensors not mapped: {', '.join(unmapped) or 'none'}", file=log)
        if skipped_stem:
            print(f"backbone-weights: the stem conv keeps its initialisation ({model.cfg.in_channels} input "
                  f"channels, the file has {src['features.0.0.weight'].shape[1]})", file=log)
        if negative:
            print(f"backbone-weights: {negative} BN gammas have negative entries; iABN uses |gamma| + eps",
                  file=log)
    return report
