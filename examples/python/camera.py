#!/usr/bin/python3
"""Panoptic tracking on camera frames from Python: load the shipped model, step through a sequence, print the
tracks of each frame and write mopt's label PNG next to the output name.

  examples/python/camera.py graphs/models/ptn_tiny_vkitti2.mopt OUT_DIR FRAME.jpg...
"""
import os
import sys

import numpy as np

import mopt


def main(argv):
    if len(argv) < 4:
        print(f"usage: {argv[0]} MODEL.mopt OUT_DIR IMAGE...", file=sys.stderr)
        return 2
    model = mopt.Model.load(argv[1])
    names = [c["name"] for c in model.classes]
    pipeline = mopt.Pipeline(model)  # one sequence; pipeline.reset() starts the next one
    os.makedirs(argv[2], exist_ok=True)
    for path in argv[3:]:
        image = mopt.read_image(path)  # H x W x 3 uint8, RGB (an OpenCV image: step(img, order="bgr"))
        frame = pipeline.step(image)
        things = [s for s in frame.segments if s["is_thing"]]
        void = np.count_nonzero(frame.class_map == mopt.VOID_CLASS)
        t = pipeline.timings
        print(f"{os.path.basename(path)}: {len(frame.segments)} segments, {len(things)} tracks, "
              f"{void} void pixels, network {t['network_ms']:.1f} ms")
        for s in things:
            x1, y1, x2, y2 = s["box"]
            print(f"  track {s['track']:3d} {names[s['class']]:8s} score {s['score']:.2f} "
                  f"box ({x1:.0f}, {y1:.0f}, {x2:.0f}, {y2:.0f}) {s['area']} px")
        out = os.path.join(argv[2], os.path.splitext(os.path.basename(path))[0] + ".png")
        frame.to_label_png(out)  # class * 1000 + track, 65535 void: what `mopt run` writes
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv))
    except mopt.Error as e:  # names the file, node or frame
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
