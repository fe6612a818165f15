"""Golden fixtures: the PyTorch values of the graph's named tensors for a seeded input.

  python3 -m mopt_export.fixtures --arch tiny --size 128x64 --max-det 20 --random-seed 0 --input-seed 0 \
      --out tests/fixtures/tiny

writes into DIR: graph.mopt (exported with --debug-outputs, so the intermediates are graph outputs),
image.npy (the NHWC input), one <tensor name>.npy per graph output (NHWC float32, det_classes int32) and
manifest.json (the model arguments, seeds, every fixture's shape and dtype, and "detection": how many
candidates passed the score threshold and survived NMS before the max_det cut). The model is rebuilt from the
same arguments and --random-seed (or --weights).

A variant set (e.g. the zero-detection one, --score-thresh 0.9999) can leave out tensors the base set already
holds (--tensors, --no-graph): the C++ test then takes the base set's image and graph, and sets the graph's one
DetectionOutput score_threshold to the manifest's config.box_score_thresh (the only attribute the option changes).
"""
import argparse
import json
import os
import sys
import time

import numpy as np

from .__main__ import add_model_args, config_from_args
from .config import ExportError


def to_nhwc(name, t):
    a = t.detach().cpu()
    if a.dim() == 4:
        a = a.permute(0, 2, 3, 1)
    a = a.contiguous().numpy()
    return a.astype(np.int32) if name == "det_classes" else a.astype(np.float32)


def _save(path, arr):
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        np.save(f, arr)
    os.replace(tmp, path)


def detection_candidates(model, ref):
    """torchvision's detection post-processing without the max_det cut: the number of detections above the score
    threshold (before NMS) and after the per-class NMS, so a fixture can prove that the cut was exercised."""
    from types import SimpleNamespace
    from torchvision.models.detection.roi_heads import RoIHeads
    cfg = model.cfg
    out_size = [(cfg.input_h, cfg.input_w)]
    cls, reg, props = ref["bbox.cls_logits"], ref["bbox.deltas"], ref["rpn.proposals"]
    det = model._tv.det
    if cfg.conventions == "efficientps":
        from . import mmdet_v1
        from .model import BOX_WEIGHTS

        def count(nms_iou):
            return mmdet_v1.detections(cls, reg, props, BOX_WEIGHTS, cfg.box_score_thresh, nms_iou, cls.shape[0] * cls.shape[1],
                                       cfg.input_h, cfg.input_w)[0].shape[0]
        after_nms, above = count(cfg.box_nms), count(1.0)
        return dict(score_thresh=float(cfg.box_score_thresh), max_det=int(cfg.max_det), above_score_thresh=int(above),
                    after_nms=int(after_nms), returned=int(ref["det_boxes"].shape[0]), max_class_score=float(
                        cls.softmax(-1)[:, 1:].max()) if cls.numel() else 0.0)
    uncut = SimpleNamespace(box_coder=det.box_coder, score_thresh=det.score_thresh, nms_thresh=det.nms_thresh,
                            detections_per_img=cls.numel())
    after_nms = RoIHeads.postprocess_detections(uncut, cls, reg, [props], out_size)[1][0].numel()
    no_nms = SimpleNamespace(box_coder=det.box_coder, score_thresh=det.score_thresh, nms_thresh=1.0,
                             detections_per_img=cls.numel())
    # nms_thresh 1.0 suppresses nothing but exact duplicates of IoU > 1 (none): the above-threshold count.
    above = RoIHeads.postprocess_detections(no_nms, cls, reg, [props], out_size)[1][0].numel()
    return dict(score_thresh=float(det.score_thresh), max_det=int(det.detections_per_img),
                above_score_thresh=int(above), after_nms=int(after_nms),
                returned=int(ref["det_boxes"].shape[0]), max_class_score=float(
                    cls.softmax(-1)[:, 1:].max()) if cls.numel() else 0.0)


def write_fixtures(model, out_dir, input_seed=0, graph_name="graph.mopt", log=print, tensors=None, keep_graph=True):
    """tensors: the graph outputs to write (None: all); keep_graph False exports to a temporary file only."""
    import tempfile
    import torch
    from .export import export_graph
    os.makedirs(out_dir, exist_ok=True)
    cfg = model.cfg
    gpath = os.path.join(out_dir, graph_name)
    if keep_graph:
        ex = export_graph(model, gpath, debug_outputs=True)
    else:
        with tempfile.TemporaryDirectory() as td:
            ex = export_graph(model, os.path.join(td, graph_name), debug_outputs=True)
        gpath = None
    names = [ex.g.tensors[i]["name"] for i in ex.outputs]
    if tensors is not None:
        unknown = sorted(set(tensors) - set(names) - {"image"})
        if unknown:
            raise ExportError(f"--tensors: {', '.join(unknown)} not a graph output (outputs: {', '.join(names)})")
    gen = torch.Generator().manual_seed(input_seed)
    image = torch.randn((1, cfg.pad_h, cfg.pad_w, cfg.in_channels), generator=gen)
    t0 = time.time()
    with torch.no_grad():
        ref = model(image.permute(0, 3, 1, 2).contiguous())
    fwd = time.time() - t0
    manifest = dict(config=cfg.to_dict(), input_seed=input_seed, graph=graph_name if keep_graph else None,
                    torch_forward_s=fwd, detection=detection_candidates(model, ref), tensors={})
    if tensors is None or "image" in tensors:
        _save(os.path.join(out_dir, "image.npy"), image.numpy())
        manifest["tensors"]["image"] = dict(shape=list(image.shape), dtype="float32")
    for idx in ex.outputs:
        name = ex.g.tensors[idx]["name"]
        if tensors is not None and name not in tensors:
            continue
        arr = to_nhwc(name, ref[name])
        declared = ex.g.tensors[idx]["shape"]
        vd = ex.g.tensors[idx]["variable_dim"]
        check = [d for i, d in enumerate(declared) if i != vd]
        if [d for i, d in enumerate(arr.shape) if i != vd] != check:
            raise ExportError(f"fixture '{name}': torch shape {list(arr.shape)} does not fit the graph's {declared}")
        _save(os.path.join(out_dir, name + ".npy"), arr)
        manifest["tensors"][name] = dict(shape=list(arr.shape), dtype=str(arr.dtype), max_abs=float(
            np.abs(arr).max()) if arr.size else 0.0)
    tmp = os.path.join(out_dir, "manifest.json.tmp")
    with open(tmp, "w") as f:
        json.dump(manifest, f, indent=1, sort_keys=True)
    os.replace(tmp, os.path.join(out_dir, "manifest.json"))
    if log:
        d = manifest["detection"]
        log(f"mopt_export.fixtures: wrote {gpath or 'no graph'} and {len(manifest['tensors'])} tensors to {out_dir} "
            f"({d['returned']} detections of {d['after_nms']} after NMS, {d['above_score_thresh']} above the score "
            f"threshold; torch forward {fwd:.1f} s)")
    return manifest


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export.fixtures", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p)
    p.add_argument("--input-seed", type=int, default=0, help="seed of the random (normalised) input image")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--tensors", help="comma-separated graph outputs (and 'image') to write (default: all)")
    p.add_argument("--no-graph", action="store_true", help="don't keep graph.mopt (a variant of a base set)")
    a = p.parse_args(argv)
    try:
        import torch
        from .model import build_model
        torch.set_num_threads(max(1, torch.get_num_threads()))
        model = build_model(config_from_args(a), a.random_seed, a.weights)
        tensors = [t for t in a.tensors.split(",") if t] if a.tensors else None
        write_fixtures(model, a.out, a.input_seed, tensors=tensors, keep_graph=not a.no_graph)
    except ExportError as e:
        print(f"mopt_export.fixtures: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
