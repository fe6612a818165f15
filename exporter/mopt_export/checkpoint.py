"""Loads EfficientPS-style checkpoints into PanopticTrackNet.

Our module names follow the EfficientPS code, so most names map one to one; the table below spells every
family out so that a checkpoint key we do not know is reported instead of silently dropped. The tracking head
has no EfficientPS counterpart: it keeps its (random) initialisation, with a warning.
"""
import re
import sys

import torch

from .config import ExportError

_CONV_BN = r"(conv|bn)\.(weight|bias|running_mean|running_var)"
_SEP = r"(depthwise_conv|pointwise_conv)\." + _CONV_BN
_IABN = r"(weight|bias|running_mean|running_var)"

# (EfficientPS key pattern, our key template). Templates use the regex groups.
NAME_MAP = [
    (r"backbone\.(conv_stem|conv_head)\.weight", r"backbone.\1.weight"),
    (r"backbone\.(bn1|bn2)\." + _IABN, r"backbone.\1.\2"),
    (r"backbone\.blocks\.(\d+)\.(\d+)\.(conv_pw|conv_dw|conv_pwl)\.weight", r"backbone.blocks.\1.\2.\3.weight"),
    (r"backbone\.blocks\.(\d+)\.(\d+)\.(bn1|bn2|bn3)\." + _IABN, r"backbone.blocks.\1.\2.\3.\4"),
    # lateral_convs_bottom.{3-L} is applied to input level L in both codes.
    (r"neck\.(lateral_convs_top|lateral_convs_bottom)\.(\d)\." + _CONV_BN, r"neck.\1.\2.\3.\4"),
    (r"neck\.fpn_convs\.(\d)\." + _CONV_BN, r"neck.fpn_convs.\1.\2.\3"),
    (r"neck\.fpn_convs\.(\d)\." + _SEP, r"neck.fpn_convs.\1.\2.\3.\4"),
    (r"semantic_head\.lateral_convs_ss\.([01])\.convs\.([0-4])\." + _SEP,
     r"semantic_head.lateral_convs_ss.\1.convs.\2.\3.\4.\5"),
    (r"semantic_head\.lateral_convs_ss\.([01])\.conv\." + _CONV_BN, r"semantic_head.lateral_convs_ss.\1.conv.\2.\3"),
    (r"semantic_head\.(lateral_convs_ls|aligning_convs)\.([01])\.convs\.([01])\." + _SEP,
     r"semantic_head.\1.\2.convs.\3.\4.\5.\6"),
    (r"semantic_head\.conv_logits\.(weight|bias)", r"semantic_head.conv_logits.\1"),
    # The stride-2 branch of LiDAR graphs (ours; EfficientPS has none).
    (r"semantic_head\.fine_lateral\." + _CONV_BN, r"semantic_head.fine_lateral.\1.\2"),
    (r"semantic_head\.fine_conv\." + _SEP, r"semantic_head.fine_conv.\1.\2.\3"),
    (r"semantic_head\.fine_logits\.(weight|bias)", r"semantic_head.fine_logits.\1"),
    (r"rpn_head\.(rpn_conv|rpn_cls|rpn_reg)\.(weight|bias)", r"rpn_head.\1.\2"),
    (r"bbox_head\.shared_fcs\.([01])\.(weight|bias)", r"bbox_head.shared_fcs.\1.\2"),
    (r"bbox_head\.(fc_cls|fc_reg)\.(weight|bias)", r"bbox_head.\1.\2"),
    (r"mask_head\.convs\.([0-3])\." + _SEP, r"mask_head.convs.\1.\2.\3.\4"),
    (r"mask_head\.(upsample|conv_logits)\.(weight|bias)", r"mask_head.\1.\2"),
    # Our own state dicts (saved with --save-state-dict) carry the tracking head under these names.
    (r"track_head\.(fc1|fc2)\.(weight|bias)", r"track_head.\1.\2"),
]
_COMPILED = [(re.compile(p + r"$"), t) for p, t in NAME_MAP]
# Keys that carry no inference state.
_IGNORED = re.compile(r".*num_batches_tracked$")


def map_name(key):
    """Our parameter name for an EfficientPS checkpoint key, or None if it has no counterpart."""
    for pat, tmpl in _COMPILED:
        m = pat.match(key)
        if m:
            return m.expand(tmpl)
    return None


def _unwrap(obj, path):
    if isinstance(obj, dict) and "state_dict" in obj and isinstance(obj["state_dict"], dict):
        obj = obj["state_dict"]
    elif isinstance(obj, dict) and "model" in obj and isinstance(obj["model"], dict):
        obj = obj["model"]
    if not isinstance(obj, dict) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise ExportError(f"{path}: not a state dict (expected a dict of tensors, or one under 'state_dict')")
    out = {}
    for k, v in obj.items():
        out[k[len("module."):] if k.startswith("module.") else k] = v
    return out


def convert_state_dict(src, model, path="<state dict>"):
    """Maps and checks; returns (our state dict, list of unused source keys, list of missing own keys)."""
    own = model.state_dict()
    mapped, unused = {}, []
    for k, v in src.items():
        if _IGNORED.match(k):
            continue
        name = map_name(k)
        if name is None or name not in own:
            unused.append(k)
            continue
        if tuple(own[name].shape) != tuple(v.shape):
            hint = ""
            if k.startswith("neck.fpn_convs.") and ".conv.weight" in k:
                hint = " (a regular 3x3 FPN conv: export with --fpn-conv regular)"
            raise ExportError(f"{path}: '{k}' has shape {list(v.shape)}, model '{name}' expects "
                              f"{list(own[name].shape)}{hint}")
        mapped[name] = v.to(own[name].dtype)
    missing = [k for k in own if k not in mapped]
    return mapped, unused, missing


def load_checkpoint(model, path_or_dict, allow_missing_prefixes=("track_head.",), log="stderr"):
    if log == "stderr":
        log = sys.stderr  # looked up at call time (tests capture it)
    if isinstance(path_or_dict, str):
        try:
            obj = torch.load(path_or_dict, map_location="cpu")
        except Exception as e:  # torch raises several types for corrupt files
            raise ExportError(f"{path_or_dict}: cannot read checkpoint: {e}") from None
        path = path_or_dict
    else:
        obj, path = path_or_dict, "<state dict>"
    src = _unwrap(obj, path)
    mapped, unused, missing = convert_state_dict(src, model, path)
    hard = [k for k in missing if not k.startswith(tuple(allow_missing_prefixes))]
    if hard:
        fpn_hint = ""
        if any(k.startswith("neck.fpn_convs.") for k in hard):
            fpn_hint = " (is --fpn-conv right for this checkpoint?)"
        raise ExportError(f"{path}: {len(hard)} model parameters are missing from the checkpoint, e.g. "
                          f"{', '.join(hard[:5])}{fpn_hint}")
    if unused and log is not None:
        print(f"mopt_export: warning: {path}: {len(unused)} checkpoint keys unused, e.g. {', '.join(unused[:5])}",
              file=log)
    soft = [k for k in missing if k not in hard]
    if soft and log is not None:
        print(f"mopt_export: warning: {path}: no weights for {', '.join(sorted({k.split('.')[0] for k in soft}))}"
              f" ({len(soft)} tensors): they keep their random initialisation", file=log)
    model.load_state_dict(mapped, strict=False)
    return dict(unused=unused, missing=missing)
