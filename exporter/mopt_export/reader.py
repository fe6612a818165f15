"""Reads a .mopt file back through the generated FlatBuffers code, and runs it with a small PyTorch
interpreter of the ops (graphs/README.md semantics). Used by the tests to check the exporter's wiring,
weight layouts and padding against the model; it is not a runtime."""

import functools
import zlib

import numpy as np
import torch
import torch.nn.functional as F

from .config import ExportError
from .fb import fbmod
from .schema import op_fields, schema

_DTYPES = {0: "F32", 1: "BF16", 2: "I8", 3: "I32"}


@functools.lru_cache(maxsize=None)
def _enum_names(name):
    cls = getattr(fbmod(name), name)
    return {v: k.rstrip("_") for k, v in vars(cls).items() if not k.startswith("__")}


def _table_fields(obj):
    """Every scalar/vector accessor of a generated attribute table, as a snake_case dict."""
    out = {}
    for attr in dir(obj):
        if attr.startswith("_") or attr in ("Init", "GetRootAs") or attr.startswith("GetRootAs"):
            continue
        if attr.endswith(("AsNumpy", "Length", "IsNone")) or "HasIdentifier" in attr:
            continue
        fn = getattr(obj, attr)
        if not callable(fn):
            continue
        snake = "".join("_" + c.lower() if c.isupper() else c for c in attr).lstrip("_")
        if hasattr(obj, attr + "AsNumpy"):
            if getattr(obj, attr + "IsNone")():
                out[snake] = []
            else:
                out[snake] = getattr(obj, attr + "AsNumpy")().tolist()
        else:
            try:
                out[snake] = fn()
            except TypeError:
                continue
    return out


def read_graph(path_or_bytes):
    data = path_or_bytes
    if isinstance(path_or_bytes, str):
        with open(path_or_bytes, "rb") as f:
            data = f.read()
    Graph = fbmod("Graph").Graph
    if not Graph.GraphBufferHasIdentifier(data, 0):
        raise ExportError("not a .mopt file (identifier is not MOPT)")
    g = Graph.GetRootAs(data, 0)
    op_names = _enum_names("OpAttributes")
    buffers, buffer_offsets, buffer_crc32 = [], [], []
    for i in range(g.BuffersLength()):
        bt = g.Buffers(i)
        arr = bt.DataAsNumpy()
        crc = bt.Crc32()
        if crc is not None and zlib.crc32(arr) != crc:
            raise ExportError(f"buffer {i}: checksum mismatch (file corrupted?)")
        buffers.append(arr)
        buffer_crc32.append(crc)
        o = bt._tab.Offset(4)
        buffer_offsets.append(bt._tab.Vector(o))
    tensors = []
    for i in range(g.TensorsLength()):
        t = g.Tensors(i)
        tensors.append(dict(name=t.Name().decode(), dtype=_DTYPES[t.Dtype()], shape=t.ShapeAsNumpy().tolist(),
                            variable_dim=t.VariableDim(), buffer=t.Buffer()))
    nodes = []
    for i in range(g.NodesLength()):
        n = g.Nodes(i)
        op = op_names[n.AttributesType()]
        cls = getattr(fbmod(op), op)
        a = cls()
        tab = n.Attributes()
        a.Init(tab.Bytes, tab.Pos)
        attrs = _table_fields(a)
        fields = op_fields(op)
        for k, v in list(attrs.items()):
            if k in fields and fields[k].type in schema().enums:  # enum values by name, as the schema has them
                attrs[k] = _enum_names(fields[k].type)[v]
        nodes.append(dict(name=n.Name().decode(), op=op, inputs=n.InputsAsNumpy().tolist(),
                          outputs=n.OutputsAsNumpy().tolist(), attrs=attrs))
    inputs = []
    for i in range(g.InputsLength()):
        gi = g.Inputs(i)
        pr = gi.Projection()
        projection = None if pr is None else dict(height=pr.Height(), width=pr.Width(),
                                                  fov_up_deg=pr.FovUpDeg(), fov_down_deg=pr.FovDownDeg())
        inputs.append(dict(tensor=gi.Tensor(), channel_order=gi.ChannelOrder(), mean=gi.MeanAsNumpy().tolist(),
                           std=gi.StdAsNumpy().tolist(), image_h=gi.ImageH(), image_w=gi.ImageW(),
                           projection=projection))
    classes = []
    for i in range(g.ClassesLength()):
        c = g.Classes(i)
        classes.append(dict(name=c.Name().decode(), is_thing=c.IsThing(), color=c.ColorAsNumpy().tolist()))
    params = {}
    for i in range(g.ParamsLength()):
        p = g.Params(i)
        params[p.Key().decode()] = p.FloatValue() if p.Type() == 0 else p.IntValue()
    return dict(format_version=g.FormatVersion(), name=(g.Name() or b"").decode(), modality=g.Modality(),
                tensors=tensors, nodes=nodes, buffers=buffers, buffer_offsets=buffer_offsets,
                buffer_crc32=buffer_crc32, inputs=inputs,
                outputs=g.OutputsAsNumpy().tolist(), classes=classes,
                param_keys=[g.Params(i).Key().decode() for i in range(g.ParamsLength())], params=params)


# ---------------------------------------------------------------------------------------------------------
# Interpreter (PyTorch functional ops on NHWC tensors).

def _nchw(x):
    return x.permute(0, 3, 1, 2)


def _nhwc(x):
    return x.permute(0, 2, 3, 1).contiguous()


def _act(y, attrs):
    a = attrs.get("activation", "None")
    if a == "Relu":
        return F.relu(y)
    if a == "LeakyRelu":
        return F.leaky_relu(y, attrs["leaky_slope"])
    if a == "Sigmoid":
        return torch.sigmoid(y)
    return y


def run_graph(graph, image_nhwc, model):
    """Runs every node. `model` supplies torchvision's proposal/detection procedures (the definition the
    runtime matches); everything else is computed from the graph alone. Returns {tensor name: tensor}."""
    from . import model as M
    from torchvision.models.detection.image_list import ImageList
    from torchvision.models.detection.roi_heads import RoIHeads
    from torchvision.models.detection.rpn import concat_box_prediction_layers

    ts = graph["tensors"]
    vals = {}
    for i, t in enumerate(ts):
        if t["buffer"] >= 0:
            raw = graph["buffers"][t["buffer"]]
            vals[i] = torch.from_numpy(np.frombuffer(raw.tobytes(), dtype=np.float32).reshape(t["shape"]).copy())
    vals[graph["inputs"][0]["tensor"]] = image_nhwc
    gin = graph["inputs"][0]
    img_size = (gin["image_h"], gin["image_w"])

    def get(i):
        return None if i < 0 else vals[i]

    for n in graph["nodes"]:
        op, a = n["op"], n["attrs"]
        x = [get(i) for i in n["inputs"]]
        if op == "Conv2d":
            w = x[1].permute(0, 3, 1, 2)
            xi = F.pad(_nchw(x[0]), [a["pad_left"], a["pad_right"], a["pad_top"], a["pad_bottom"]])
            y = F.conv2d(xi, w, x[2], (a["stride_h"], a["stride_w"]), 0, (a["dilation_h"], a["dilation_w"]),
                         a["groups"])
            y = _act(_nhwc(y), a)
            if len(x) > 3 and x[3] is not None:
                y = y + x[3]
            out = [y]
        elif op == "ConvTranspose2d":
            w = x[1].permute(3, 0, 1, 2)  # [Cin, Cout, KH, KW]
            y = F.conv_transpose2d(_nchw(x[0]), w, x[2], (a["stride_h"], a["stride_w"]))
            out = [_act(_nhwc(y), a)]
        elif op == "BatchNorm":
            g = x[1].abs() + a["epsilon"] if a["mode"] == "InPlaceABN" else x[1]
            scale = g / torch.sqrt(x[4] + a["epsilon"])
            out = [_act(x[0] * scale + (x[2] - x[3] * scale), a)]
        elif op == "Add":
            out = [_act(x[0] + x[1], a)]
        elif op == "Concat":
            out = [torch.cat(x, a["axis"])]
        elif op == "ResizeNearest":
            out = [_nhwc(F.interpolate(_nchw(x[0]), size=(a["out_h"], a["out_w"]), mode="nearest"))]
        elif op == "ResizeBilinear":
            out = [_nhwc(F.interpolate(_nchw(x[0]), size=(a["out_h"], a["out_w"]), mode="bilinear",
                                       align_corners=False))]
        elif op == "Slice":
            out = [x[0][tuple(slice(b, e) for b, e in zip(a["begin"], a["end"]))]]
        elif op == "Linear":
            y = x[0].reshape(x[0].shape[0], -1) @ x[1].t()
            if x[2] is not None:
                y = y + x[2]
            out = [_act(y, a)]
        elif op == "AnchorProposals":
            nl = len(a["strides"])
            logits = [_nchw(t) for t in x[:nl]]
            deltas = [_nchw(t) for t in x[nl:]]
            rpn = model._tv.rpn
            image = torch.zeros((1, 1, image_nhwc.shape[1], image_nhwc.shape[2]))
            images = ImageList(image, [img_size])
            anchors = rpn.anchor_generator(images, logits)
            obj, d = concat_box_prediction_layers(logits, deltas)
            props = rpn.box_coder.decode(d, anchors).view(1, -1, 4)
            b, s = rpn.filter_proposals(props, obj, [img_size], [o[0].numel() for o in logits])
            out = [b[0], s[0]]
        elif op == "MultiLevelRoIAlign":
            mod = M.MultiLevelRoIAlign(a["output_h"], tuple(a["strides"]), a["sampling_ratio"])
            out = [_nhwc(mod(x[0], [_nchw(f) for f in x[1:]]))]
        elif op == "DetectionOutput":
            b, s, l = RoIHeads.postprocess_detections(model._tv.det, x[1], x[2], [x[0]], [img_size])
            out = [b[0], s[0], (l[0] - 1).to(torch.int32)]
        elif op == "MaskSelect":
            lab = x[1].long() + 1
            out = [x[0][torch.arange(x[0].shape[0]), :, :, lab].unsqueeze(-1)]
        elif op == "MaskPool":
            w = F.max_pool2d(torch.sigmoid(_nchw(x[0])), 2)
            f = _nchw(x[1])
            out = [(w * f).sum((2, 3)) / (w.sum((2, 3)) + a["epsilon"])]
        elif op == "ClassSlice":
            k = a["slice_size"]
            y = x[0].view(x[0].shape[0], -1, k)
            out = [y[torch.arange(y.shape[0]), x[1].long()]]
        else:
            raise ExportError(f"interpreter: op {op} not implemented")
        for i, o in zip(n["outputs"], out):
            vals[i] = o
    return {ts[i]["name"]: v for i, v in vals.items() if ts[i]["buffer"] < 0}
