"""Writes a synthetic checkpoint in EfficientPS's form: an mmcv-style {"meta", "state_dict"} with EfficientPS's
parameter names, DataParallel's "module." prefix, BatchNorm's num_batches_tracked, and no tracking head (EfficientPS
has none). The weights are the exporter's seeded random ones, so a test can compare mopt with PyTorch on it.

  /usr/bin/python3 exporter/tests/tools/efficientps_checkpoint.py OUT.pt --arch tiny --size 128x64 --random-seed 4
"""
import argparse
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))

import torch  # noqa: E402

from mopt_export.__main__ import add_model_args, config_from_args  # noqa: E402
from mopt_export.model import build_model  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("out")
    add_model_args(p)
    a = p.parse_args()
    model = build_model(config_from_args(a), a.random_seed)
    state = {}
    for k, v in model.state_dict().items():
        if k.startswith("track_head."):
            continue
        state["module." + k] = v.clone()
        if k.endswith(".running_var"):
            state["module." + k[:-len("running_var")] + "num_batches_tracked"] = torch.tensor(1000)
    tmp = a.out + ".tmp"
    torch.save({"meta": {"mmdet_version": "1.0rc0", "config": "efficientPS_singlegpu_sample.py"},
                "state_dict": state}, tmp)
    os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
