"""ONNX export of the dense part (backbone, FPN, semantic head, RPN head convs) for peer benchmarks.

ONNX uses NCHW: input 'image' [1, C, H_pad, W_pad]; outputs semantic_logits [1, C, H, W] (cropped), fpn.p4..p32
and the RPN objectness/deltas maps. The proposal/detection/mask/tracking part is not in the ONNX file.
"""
import os
import warnings

import torch
import torch.nn as nn

from . import model as M
from .config import ExportError


class DensePart(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, image):
        out = self.model.dense(image)
        p = [out[f"fpn.p{s}"] for s in M.STRIDES]
        logits, deltas = self.model.rpn_head(p)
        return tuple([out["semantic_logits"]] + p + logits + deltas)


def output_names():
    return (["semantic_logits"] + [f"fpn.p{s}" for s in M.STRIDES] + [f"rpn.objectness_p{s}" for s in M.STRIDES]
            + [f"rpn.deltas_p{s}" for s in M.STRIDES])


def export_onnx(model, path, opset=13):
    cfg = model.cfg
    x = torch.zeros((1, cfg.in_channels, cfg.pad_h, cfg.pad_w))
    tmp = path + ".tmp"
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # tracer notes on the static TF-same pads
            torch.onnx.export(DensePart(model.eval()), (x,), tmp, input_names=["image"],
                              output_names=output_names(), opset_version=opset, do_constant_folding=True)
    except Exception as e:
        raise ExportError(f"ONNX export to {path} failed: {e}") from None
    os.replace(tmp, path)
