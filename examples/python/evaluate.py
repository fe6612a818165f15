#!/usr/bin/python3
"""Generate a synthetic sequence, run the shipped model over it and evaluate, all from Python: the notebook
walk-through of docs/python.md as one script.

  examples/python/evaluate.py graphs/models/ptn_tiny_vkitti2.mopt WORK_DIR [FRAMES]
"""
import os
import sys

import mopt


def main(argv):
    if len(argv) < 3:
        print(f"usage: {argv[0]} MODEL.mopt WORK_DIR [FRAMES]", file=sys.stderr)
        return 2
    model = mopt.Model.load(argv[1])
    work = argv[2]
    frames = int(argv[3]) if len(argv) > 3 else 5
    gt, pred = os.path.join(work, "gt"), os.path.join(work, "pred")
    mopt.synth(gt, frames=frames, seed=1000)  # Virtual KITTI 2 layout, with ground truth
    for source, frame in mopt.run(model, gt, pred):  # label PNGs where `mopt run` writes them
        print(f"{os.path.basename(source)}: {len(frame.segments)} segments")
    report = mopt.evaluate(gt, pred)  # what `mopt eval --json` writes
    a, tr = report["all"], report["tracking"]
    print(f"frames {report['frames']}, sequences {report['sequences']}")
    print(f"PQ {a['PQ']:.3f}  SQ {a['SQ']:.3f}  RQ {a['RQ']:.3f}  PTQ {a['PTQ']:.3f}  sPTQ {a['sPTQ']:.3f}")
    print(f"HOTA {tr['HOTA']:.3f}  DetA {tr['DetA']:.3f}  AssA {tr['AssA']:.3f}  IDF1 {tr['IDF1']:.3f}  "
          f"MOTSA {a['MOTSA']:.3f}  IDS {a['IDS']}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv))
    except mopt.Error as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
