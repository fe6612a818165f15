#!/usr/bin/python3
"""Pipeline.step per-frame cost from Python (mopt.Pipeline.step) against C++ (mopt::Pipeline::step) on the same
frames of the shipped camera model: a benchmark, not a test. The two sides run in turns (ROUNDS times), each a
fresh sequence of the frames repeated REPEATS times, and the medians of the per-sequence means are compared. The
C++ side runs twice a round: with glibc's default malloc settings, and with those the module makes at import
(MOPT_BENCH_MALLOPT=1; runtime/python/src/module.cc).

  runtime/python/benchmarks/bench_step.py [--build build] [--frames 20] [--rounds 5] [--repeats 3] [--threads 0]

It makes its frames with `mopt synth` (seed 1000, 1242x375 JPEG, letterboxed by the 624x188 model) and builds the
C++ side (target mopt_bench_step) when missing.
"""
import argparse
import glob
import os
import statistics
import subprocess
import sys
import tempfile
import time

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))


def cpu_model():
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default=os.path.join(REPO, "build"))
    ap.add_argument("--model", default=os.path.join(REPO, "graphs", "models", "ptn_tiny_vkitti2.mopt"))
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0)
    a = ap.parse_args()
    sys.path.insert(0, os.path.join(a.build, "python"))
    import mopt

    cpp = os.path.join(a.build, "python", "mopt_bench_step")
    if not os.path.exists(cpp):
        subprocess.check_call(["cmake", "--build", a.build, "--target", "mopt_bench_step"])
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.check_call([os.path.join(a.build, "mopt"), "synth", "--out", tmp, "--frames", str(a.frames),
                               "--seed", "1000"], stdout=subprocess.DEVNULL)
        files = sorted(glob.glob(os.path.join(tmp, "Scene01", "clone", "frames", "rgb", "Camera_0", "*.jpg")))
        model = mopt.Model.load(a.model)
        pipeline = mopt.Pipeline(model, threads=a.threads)
        images = [mopt.read_image(f) for f in files]
        pipeline.step(images[0])
        py, cc, py_in, cc_in, cc_same = [], [], [], [], []
        for _ in range(a.rounds):
            for _ in range(a.repeats):
                pipeline.reset()
                total = inside = 0.0
                for img in images:
                    t0 = time.perf_counter()
                    pipeline.step(img)
                    total += time.perf_counter() - t0
                    t = pipeline.timings
                    inside += t["preprocess_ms"] + t["network_ms"] + t["postops_ms"]
                py.append(1000 * total / len(images))
                py_in.append(inside / len(images))
            for same in ("0", "1"):
                out = subprocess.run([cpp, a.model, str(a.repeats), str(a.threads), *files], capture_output=True,
                                     text=True, check=True, env=dict(os.environ, MOPT_BENCH_MALLOPT=same)).stdout
                for line in out.splitlines():
                    wall, inside = map(float, line.split())
                    if same == "1":
                        cc_same.append(wall)
                    else:
                        cc.append(wall)
                        cc_in.append(inside)
    p, c = statistics.median(py), statistics.median(cc)
    print(f"CPU: {cpu_model()} ({os.cpu_count()} logical CPUs), threads {a.threads or 'all'}")
    print(f"model: {os.path.relpath(a.model, REPO)}, {len(files)} frames 1242x375, "
          f"{a.rounds} rounds x {a.repeats} sequences per side")
    cs = statistics.median(cc_same)
    print(f"C++    Pipeline::step: median {c:.3f} ms/frame (min {min(cc):.3f}); with the module's malloc "
          f"settings {cs:.3f} (min {min(cc_same):.3f})")
    print(f"Python Pipeline.step:  median {p:.3f} ms/frame (min {min(py):.3f})")
    print(f"Python - C++: {p - c:+.3f} ms/frame ({100 * (p - c) / c:+.1f} %); against C++ with the same malloc "
          f"settings {p - cs:+.3f} ms/frame ({100 * (p - cs) / cs:+.1f} %)")
    # What a step costs beyond its own timed stages (preprocess + network + post-ops), on each side: the
    # binding's own cost is the difference, free of the machine's load on the stages.
    po = statistics.median(w - i for w, i in zip(py, py_in))
    co = statistics.median(w - i for w, i in zip(cc, cc_in))
    print(f"outside the timed stages: C++ {co:.3f} ms/frame, Python {po:.3f} ms/frame "
          f"(the binding: {po - co:+.3f} ms, {100 * (po - co) / c:+.2f} % of a C++ step)")


if __name__ == "__main__":
    main()
