"""Golden fixtures: the PyTorch values of the graph's named tensors for a seeded input.

  python3 -m mopt_export.fixtures --arch tiny --input 64x128 --max-det 20 --random-seed 0 --input-seed 0 \
      --out tests/fixtures/tiny

writes into DIR: graph.mopt (exported with --debug-outputs, so the intermediates are graph outputs),
image.npy (the NHWC input), one <tensor name>.npy per graph output (NHWC float32, det_classes int32) and
manifest.json (the model arguments, seeds and every fixture's shape and dtype). The model is rebuilt from the
same arguments and --random-seed (or --weights).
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


def write_fixtures(model, out_dir, input_seed=0, graph_name="graph.mopt", log=print):
    import torch
    from .export import export_graph
    os.makedirs(out_dir, exist_ok=True)
    cfg = model.cfg
    gpath = os.path.join(out_dir, graph_name)
    ex = export_graph(model, gpath, debug_outputs=True)
    gen = torch.Generator().manual_seed(input_seed)
    image = torch.randn((1, cfg.pad_h, cfg.pad_w, cfg.in_channels), generator=gen)
    t0 = time.time()
    with torch.no_grad():
        ref = model(image.permute(0, 3, 1, 2).contiguous())
    fwd = time.time() - t0
    manifest = dict(config=cfg.to_dict(), input_seed=input_seed, graph=graph_name, torch_forward_s=fwd,
                    tensors={})
    _save(os.path.join(out_dir, "image.npy"), image.numpy())
    manifest["tensors"]["image"] = dict(shape=list(image.shape), dtype="float32")
    for idx in ex.outputs:
        name = ex.g.tensors[idx]["name"]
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
        log(f"mopt_export.fixtures: wrote {gpath} and {len(manifest['tensors'])} tensors to {out_dir} "
            f"({manifest['tensors']['det_boxes']['shape'][0]} detections, torch forward {fwd:.1f} s)")
    return manifest


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export.fixtures", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_model_args(p)
    p.add_argument("--input-seed", type=int, default=0, help="seed of the random (normalised) input image")
    p.add_argument("--out", required=True, help="output directory")
    a = p.parse_args(argv)
    try:
        import torch
        from .model import build_model
        torch.set_num_threads(max(1, torch.get_num_threads()))
        model = build_model(config_from_args(a), a.random_seed, a.weights)
        write_fixtures(model, a.out, a.input_seed)
    except ExportError as e:
        print(f"mopt_export.fixtures: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
