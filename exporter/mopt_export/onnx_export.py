"""ONNX export of the dense part (backbone, FPN, semantic head, RPN head convs) for peer benchmarks.

ONNX uses NCHW: input 'image' [1, C, H_pad, W_pad]; outputs semantic_logits [1, C, H, W] (cropped), fpn.p4..p32
and the RPN objectness/deltas maps. The proposal/detection/mask/tracking part is not in the ONNX file. The
TF-same pads are folded into the Conv nodes (fold_pads), as ONNX Runtime runs them best.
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


def _constant_values(g):
    """Values of the graph's initializers, Constant nodes and of the small subgraphs computed from them alone
    (torch writes F.pad's pads as Concat/Reshape/Transpose/Slice/Cast of constants)."""
    import numpy as np
    from onnx import helper, mapping, numpy_helper
    value = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    attrs = lambda n: {a.name: helper.get_attribute_value(a) for a in n.attribute}  # noqa: E731
    progress = True
    while progress:
        progress = False
        for n in g.node:
            if n.output[0] in value or not all(i in value for i in n.input if i):
                continue
            a, x = attrs(n), [value[i] if i else None for i in n.input]
            if n.op_type == "Constant":
                y = numpy_helper.to_array(a["value"])
            elif n.op_type == "ConstantOfShape":
                fill = numpy_helper.to_array(a["value"]) if "value" in a else np.zeros(1, np.float32)
                y = np.full(tuple(int(v) for v in x[0]), fill.reshape(-1)[0], fill.dtype)
            elif n.op_type == "Concat":
                y = np.concatenate(x, axis=a["axis"])
            elif n.op_type == "Reshape":
                shape = [int(v) if v != 0 else x[0].shape[k] for k, v in enumerate(x[1])]
                y = x[0].reshape(shape)
            elif n.op_type == "Transpose":
                y = np.transpose(x[0], a.get("perm"))
            elif n.op_type == "Cast":
                y = x[0].astype(mapping.TENSOR_TYPE_TO_NP_TYPE[a["to"]])
            elif n.op_type == "Slice":
                data, starts, ends = x[0], x[1], x[2]
                axes = x[3] if len(x) > 3 and x[3] is not None else range(len(starts))
                steps = x[4] if len(x) > 4 and x[4] is not None else [1] * len(starts)
                index = [slice(None)] * data.ndim
                for st, en, ax, sp in zip(starts, ends, axes, steps):
                    index[int(ax)] = slice(int(st), int(en), int(sp))
                y = data[tuple(index)]
            else:
                continue
            value[n.output[0]] = y
            progress = True
    return value


def fold_pads(proto):
    """Folds each zero Pad (spatial only) that feeds a single Conv into the Conv's own, possibly asymmetric, pads:
    the TF-same padding as ONNX Runtime runs it best. Returns how many were folded."""
    import numpy as np
    from onnx import helper
    g = proto.graph
    value = _constant_values(g)
    users = {}
    for n in g.node:
        for i in n.input:
            users.setdefault(i, []).append(n)
    graph_outputs = {o.name for o in g.output}
    folded, remove = 0, []
    for n in g.node:
        if n.op_type != "Pad" or n.output[0] in graph_outputs:
            continue
        mode = next((helper.get_attribute_value(a) for a in n.attribute if a.name == "mode"), b"constant")
        if mode not in (b"constant", "constant") or len(n.input) < 2 or n.input[1] not in value:
            continue
        if len(n.input) > 2 and n.input[2] and (n.input[2] not in value or np.any(value[n.input[2]] != 0)):
            continue
        pads = [int(v) for v in value[n.input[1]].reshape(-1)]
        if len(pads) != 8 or any(pads[i] != 0 for i in (0, 1, 4, 5)) or any(v < 0 for v in pads):
            continue
        conv = users.get(n.output[0], [])
        if len(conv) != 1 or conv[0].op_type != "Conv" or conv[0].input[0] != n.output[0]:
            continue
        conv = conv[0]
        old = next((list(helper.get_attribute_value(a)) for a in conv.attribute if a.name == "pads"), [0, 0, 0, 0])
        new = [old[0] + pads[2], old[1] + pads[3], old[2] + pads[6], old[3] + pads[7]]
        for a in list(conv.attribute):
            if a.name in ("pads", "auto_pad"):
                conv.attribute.remove(a)
        conv.attribute.append(helper.make_attribute("pads", new))
        conv.input[0] = n.input[0]
        remove.append(n)
        folded += 1
    for n in remove:
        g.node.remove(n)
    return folded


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
    import onnx
    proto = onnx.load(tmp)
    fold_pads(proto)
    onnx.checker.check_model(proto)
    onnx.save(proto, tmp)
    os.replace(tmp, path)
