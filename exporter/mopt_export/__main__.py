"""python3 -m mopt_export --arch b5 --classes vkitti2 --size 1248x384 --random-seed 0 --out ptn_b5.mopt"""
import argparse
import os
import sys
import time

from .config import (BACKBONE_VARIANTS, CLASS_SETS, ExportError, ModelConfig, parse_floats, parse_size,
                     refuse_old_input)


def add_model_args(p):
    p.add_argument("--arch", default="b5", choices=sorted(BACKBONE_VARIANTS), help="backbone variant (b5)")
    p.add_argument("--classes", default="vkitti2", choices=sorted(CLASS_SETS), help="class set (vkitti2)")
    p.add_argument("--size", default="1248x384",
                   help="unpadded input WIDTHxHEIGHT; the graph pads each side to /32 (1248x384)")
    p.add_argument("--input", help=argparse.SUPPRESS)  # the old HxW spelling: refused with the new one
    p.add_argument("--in-channels", type=int, choices=(3, 5), help="input channels (default: from the class set)")
    p.add_argument("--num-stuff", type=int, help="override the number of stuff classes")
    p.add_argument("--num-thing", type=int, help="override the number of thing classes")
    p.add_argument("--max-det", type=int, default=100, help="maximum detections (100)")
    p.add_argument("--score-thresh", type=float, default=0.5,
                   help="detection score threshold (torchvision box_score_thresh; DetectionOutput score_threshold) (0.5)")
    p.add_argument("--fpn-conv", default="separable", choices=("separable", "regular"),
                   help="FPN output convs: separable (paper) or regular (EfficientPS code/checkpoints)")
    p.add_argument("--conventions", default="torchvision", choices=("torchvision", "efficientps"),
                   help="instance-head box conventions and input normalisation: torchvision (the default graphs) "
                        "or efficientps (mmdetection v1: +1 box widths, its anchors and legacy RoIAlign; "
                        "EfficientPS's mean/std), for checkpoints trained with EfficientPS")
    p.add_argument("--u-a", type=int, help="minimum stuff area (default: the class set's, scaled by input area)")
    p.add_argument("--distance-gate", type=float, default=0.0, help="embedding distance gate (<= 0: none)")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                   help="post-op default written to the metadata: " + ", ".join(POSTOP_KEYS))
    p.add_argument("--random-seed", type=int, default=0, help="seed of the random weights (0)")
    p.add_argument("--weights", help="a state dict / EfficientPS checkpoint to load (.pt)")
    p.add_argument("--anchor-sizes", help="RPN anchor sizes P4,P8,P16,P32 (default: the modality's: camera "
                                          "32,64,128,256; LiDAR 16,32,64,128); as the model was trained with")
    p.add_argument("--anchor-ratios", help="RPN anchor h/w ratios (default: camera 0.5,1,2; LiDAR "
                                           "0.125,0.25,0.5,1,2); as the model was trained with")


POSTOP_KEYS = {"u_s": float, "u_p": float, "u_a": int, "n_t": int, "distance_gate": float,
               "box_iou_weight": float, "overlap_thr": float, "mask_logit_scale": float}


def postop_overrides(items):
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in POSTOP_KEYS:
            raise ExportError(f"--param '{item}': expected KEY=VALUE with KEY one of {', '.join(POSTOP_KEYS)}")
        try:
            out[key] = POSTOP_KEYS[key](value)
        except ValueError:
            raise ExportError(f"--param '{item}': '{value}' is not a valid {POSTOP_KEYS[key].__name__}") from None
    return out


def config_from_args(a):
    refuse_old_input(a.input)
    h, w = parse_size(a.size)
    extra = postop_overrides(getattr(a, "param", []))
    extra.setdefault("u_a", a.u_a)
    extra.setdefault("distance_gate", a.distance_gate)
    sizes = parse_floats(getattr(a, "anchor_sizes", None), "--anchor-sizes")
    ratios = parse_floats(getattr(a, "anchor_ratios", None), "--anchor-ratios")
    return ModelConfig(arch=a.arch, classes=a.classes, in_channels=a.in_channels, num_stuff=a.num_stuff,
                       num_thing=a.num_thing, input_h=h, input_w=w, max_det=a.max_det, fpn_conv=a.fpn_conv,
                       conventions=a.conventions, box_score_thresh=a.score_thresh, anchor_sizes=sizes, anchor_ratios=ratios, **extra)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export", description="Export PanopticTrackNet to .mopt")
    add_model_args(p)
    p.add_argument("--out", required=True, help="output .mopt file")
    p.add_argument("--onnx", help="also write the dense part as ONNX to this file")
    p.add_argument("--debug-outputs", action="store_true",
                   help="add the intermediate tensors (backbone stages, FPN, proposals) to the graph outputs")
    p.add_argument("--save-state-dict", help="also save the model's state dict (.pt)")
    p.add_argument("--dense-only", action="store_true",
                   help="only the nodes the --onnx export holds (backbone, FPN, semantic head, RPN convs; outputs "
                        "as the ONNX's): a graph for peer benchmarks, not for mopt run")
    a = p.parse_args(argv)
    try:
        import torch
        from .export import export_graph
        from .model import build_model
        cfg = config_from_args(a)
        t0 = time.time()
        model = build_model(cfg, a.random_seed, a.weights)
        t1 = time.time()
        ex = export_graph(model, a.out, debug_outputs=a.debug_outputs, dense_only=a.dense_only)
        t2 = time.time()
        print(f"mopt_export: wrote {a.out}: {len(ex.g.nodes)} nodes, {len(ex.g.tensors)} tensors, "
              f"{os.path.getsize(a.out) / 1e6:.1f} MB (model {t1 - t0:.1f} s, export {t2 - t1:.1f} s)")
        if a.onnx:
            from .onnx_export import export_onnx
            export_onnx(model, a.onnx)
            print(f"mopt_export: wrote {a.onnx}")
        if a.save_state_dict:
            torch.save(model.state_dict(), a.save_state_dict)
            print(f"mopt_export: wrote {a.save_state_dict}")
    except ExportError as e:
        print(f"mopt_export: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
