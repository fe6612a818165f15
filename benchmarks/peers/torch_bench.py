"""PyTorch (Debian's 1.13, eager) as a second peer: the dense part that the ONNX export holds (backbone, FPN,
semantic head, RPN convs), the same seeded weights as the exporter's, each InPlaceABN folded into the conv before
it (only its activation is left) and channels-last tensors. For benchmarks/peers/peers.py.

  /usr/bin/python3 torch_bench.py INPUT.npy THREADS WARMUP RUNS -- <exporter model arguments>

INPUT.npy is mopt's NHWC image. Prints one JSON line: {"version", "times_ms", "folded", "max_rel_err_of_folding"}.
"""
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "exporter"))
from mopt_export.__main__ import add_model_args, config_from_args  # noqa: E402
from mopt_export.model import InPlaceABN, build_model  # noqa: E402
from mopt_export.onnx_export import DensePart  # noqa: E402


@torch.no_grad()
def fold_batch_norms(model):
    """Each InPlaceABN registered right after a conv in its parent is folded into that conv; it keeps only its
    activation. Returns how many were folded."""
    folded = 0
    for parent in model.modules():
        children = list(parent.named_children())
        for (_, conv), (_, bn) in zip(children, children[1:]):
            if not isinstance(conv, torch.nn.Conv2d) or not isinstance(bn, InPlaceABN):
                continue
            scale = (bn.weight.abs() + bn.eps) / torch.sqrt(bn.running_var + bn.eps)
            bias = conv.bias if conv.bias is not None else torch.zeros_like(bn.running_mean)
            conv.weight.mul_(scale.reshape(-1, 1, 1, 1))
            conv.bias = torch.nn.Parameter((bias - bn.running_mean) * scale + bn.bias)
            leaky = bn.activation == "leaky_relu"
            slope = bn.activation_param
            bn.forward = (lambda x, s=slope: F.leaky_relu(x, s)) if leaky else (lambda x: x)
            folded += 1
    return folded


def main():
    sep = sys.argv.index("--")
    input_npy, threads, warmup, runs = sys.argv[1:sep]
    p = __import__("argparse").ArgumentParser()
    add_model_args(p)
    a = p.parse_args(sys.argv[sep + 1:])
    torch.set_num_threads(int(threads))
    model = build_model(config_from_args(a), a.random_seed, a.weights).eval()
    x = torch.from_numpy(np.load(input_npy)).permute(0, 3, 1, 2).contiguous()
    dense = DensePart(model)
    with torch.inference_mode():
        want = dense(x)[0]
    folded = fold_batch_norms(model)
    dense = DensePart(model).to(memory_format=torch.channels_last)
    x = x.contiguous(memory_format=torch.channels_last)
    times = []
    with torch.inference_mode():
        for _ in range(int(warmup)):
            got = dense(x)[0]
        for _ in range(int(runs)):
            t = time.perf_counter()
            got = dense(x)[0]
            times.append((time.perf_counter() - t) * 1e3)
    err = float((got - want).abs().max() / want.abs().max())
    print(json.dumps({"version": torch.__version__, "times_ms": times, "folded": folded,
                      "max_rel_err_of_folding": err}))


if __name__ == "__main__":
    main()
