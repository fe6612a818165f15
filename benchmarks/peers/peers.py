"""mopt against ONNX Runtime (and PyTorch eager) on the same B5 weights and input, alternately in one sitting.
Run through benchmarks/peers/run.sh, which installs onnxruntime-node and builds mopt first.

For each graph (camera 1248x384 with separable and with regular FPN convs, LiDAR 2048x64) the exporter writes,
from one seeded model: the full .mopt, a --dense-only .mopt (exactly the nodes of the ONNX: backbone, FPN,
semantic head, RPN convs) and the ONNX of that dense part (TF-same pads folded into the Conv nodes). Each round
runs, in alternating order, ONNX Runtime (CPU EP, all optimisations, THREADS intra-op threads, 6 warm-up runs),
`mopt bench` on the dense and on the full graph, and PyTorch eager (channels-last, BN folded). The table gives
medians over all rounds' timed runs, min-max, and the ratios mopt / ORT. The first round also checks that ORT's
and mopt's semantic logits agree (max |d| / max |ORT| <= 1e-4).
"""
import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))
GRAPHS = {
    "camera": "--arch b5 --classes vkitti2 --size 1248x384 --random-seed 0",
    "camera-regular": "--arch b5 --classes vkitti2 --size 1248x384 --random-seed 0 --fpn-conv regular",
    "lidar": "--arch b5 --classes semantickitti --size 2048x64 --random-seed 0",
}


def run(cmd, **kw):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)
    if r.returncode != 0:
        sys.exit(f"peers.py: '{' '.join(cmd)}' failed ({r.returncode}):\n{r.stderr[-3000:]}")
    return r.stdout


def export(name, work):
    d = os.path.join(work, name)
    os.makedirs(d, exist_ok=True)
    full, dense, onnx = (os.path.join(d, f) for f in ("full.mopt", "dense.mopt", "dense.onnx"))
    args = GRAPHS[name].split()
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "exporter"))
    stamp = os.path.join(d, "args.txt")
    if not (os.path.exists(stamp) and open(stamp).read() == GRAPHS[name]):
        print(f"peers.py: exporting {name} ({GRAPHS[name]})", flush=True)
        run(["/usr/bin/python3", "-m", "mopt_export", *args, "--out", full, "--onnx", onnx], env=env)
        run(["/usr/bin/python3", "-m", "mopt_export", *args, "--dense-only", "--out", dense], env=env)
        with open(stamp, "w") as f:
            f.write(GRAPHS[name])
    return full, dense, onnx


def mopt_bench(mopt, graph, threads, runs, isa, save=None):
    cmd = [mopt, "bench", graph, "--threads", str(threads), "--warmup", "2", "--warmup-min-secs", "0",
           "--runs", str(runs), "--min-secs", "0", "--input", graph + ".input.npy", "--json", graph + ".json"]
    if isa:
        cmd += ["--isa", isa]
    if save:
        cmd += ["--save-outputs", save]
    run(cmd)
    with open(graph + ".json") as f:
        j = json.load(f)
    return j["times_ms"], j["kernels"]


def summary(times):
    return dict(median=statistics.median(times), min=min(times), max=max(times), n=len(times))


def cpu_model():
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mopt", default=os.path.join(ROOT, "build", "mopt"))
    p.add_argument("--work", default=os.path.join(ROOT, "build", "peers"))
    p.add_argument("--graphs", default="camera,camera-regular,lidar")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--runs", type=int, default=3, help="timed runs per peer and round")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--isa", help="mopt bench --isa (e.g. avx2 on an AVX-512 machine)")
    p.add_argument("--no-torch", action="store_true")
    p.add_argument("--tiny", action="store_true", help="the tiny arch instead of B5: a check of the harness in seconds")
    a = p.parse_args()
    a.work, a.mopt = os.path.abspath(a.work), os.path.abspath(a.mopt)
    if a.tiny:
        for k in GRAPHS:
            GRAPHS[k] = GRAPHS[k].replace("--arch b5", "--arch tiny")
        a.work += "-tiny"
    rows = {}
    for name in a.graphs.split(","):
        full, dense, onnx = export(name, a.work)
        cfg = GRAPHS[name].split()
        size = cfg[cfg.index("--size") + 1].split("x")
        w, h = int(size[0]), int(size[1])
        c = 5 if "semantickitti" in cfg else 3
        img = np.random.RandomState(0).randn(1, (h + 31) // 32 * 32, (w + 31) // 32 * 32, c).astype(np.float32)
        for g in (full, dense):
            np.save(g + ".input.npy", img)
        times = {"ort": [], "mopt_dense": [], "mopt_full": [], "torch": []}
        versions, parity = {}, None
        for r in range(a.rounds):
            order = ["ort", "mopt_dense", "mopt_full", "torch"]
            if r % 2:
                order.reverse()
            for peer in order:
                if peer == "ort":
                    out = run(["node", os.path.join(HERE, "ort_bench.js"), onnx, dense + ".input.npy",
                               str(a.threads), "6", str(a.runs), os.path.join(a.work, name, "ort_semantic.npy")],
                              cwd=HERE)
                    j = json.loads(out.strip().splitlines()[-1])
                    times["ort"] += j["times_ms"]
                    versions["ort"] = j["version"]
                elif peer == "mopt_dense":
                    save = os.path.join(a.work, name, "mopt_out") if r == 0 else None
                    t, versions["mopt_kernels"] = mopt_bench(a.mopt, dense, a.threads, a.runs, a.isa, save)
                    times["mopt_dense"] += t
                elif peer == "mopt_full":
                    times["mopt_full"] += mopt_bench(a.mopt, full, a.threads, a.runs, a.isa)[0]
                elif not a.no_torch:
                    out = run(["/usr/bin/python3", os.path.join(HERE, "torch_bench.py"), dense + ".input.npy",
                               str(a.threads), "2", str(a.runs), "--", *cfg])
                    j = json.loads(out.strip().splitlines()[-1])
                    times["torch"] += j["times_ms"]
                    versions["torch"] = j["version"]
            if r == 0:
                ours = np.load(os.path.join(a.work, name, "mopt_out", "semantic_logits.npy"))
                theirs = np.load(os.path.join(a.work, name, "ort_semantic.npy")).transpose(0, 2, 3, 1)
                parity = float(np.abs(ours - theirs).max() / np.abs(theirs).max())
            print(f"peers.py: {name}: round {r + 1}/{a.rounds} done", flush=True)
        rows[name] = dict(times={k: summary(v) for k, v in times.items() if v}, versions=versions, parity=parity)
    info = dict(cpu=cpu_model(), date=datetime.date.today().isoformat(), threads=a.threads, rounds=a.rounds,
                runs_per_round=a.runs, isa=a.isa or "best")
    print(f"\nCPU: {info['cpu']}; mopt kernels: {next(iter(rows.values()))['versions'].get('mopt_kernels')}; "
          f"{a.threads} threads; {a.rounds} rounds x {a.runs} runs; {info['date']}")
    print("| graph | ORT dense (ms) | mopt dense (ms) | mopt / ORT | PyTorch dense (ms) | mopt full (ms) | "
          "full / ORT dense | logits max|d|/max|ORT| |")
    print("|---|---|---|---|---|---|---|---|")
    fmt = lambda s: f"{s['median']:.0f} [{s['min']:.0f}-{s['max']:.0f}]"  # noqa: E731
    for name, row in rows.items():
        t = row["times"]
        ort, md, mf = t["ort"]["median"], t["mopt_dense"]["median"], t["mopt_full"]["median"]
        torch_cell = fmt(t["torch"]) if "torch" in t else "-"
        ok = "ok" if row["parity"] is not None and row["parity"] <= 1e-4 else "FAIL"
        print(f"| {name} | {fmt(t['ort'])} | {fmt(t['mopt_dense'])} | {md / ort:.2f} | {torch_cell} | "
              f"{fmt(t['mopt_full'])} | {mf / ort:.2f} | {row['parity']:.1e} ({ok}) |")
    print(f"\nONNX Runtime {next(iter(rows.values()))['versions'].get('ort')} (onnxruntime-node, CPU EP); "
          f"PyTorch {next(iter(rows.values()))['versions'].get('torch', '-')}")
    with open(os.path.join(a.work, "peers.json"), "w") as f:
        json.dump(dict(info=info, rows=rows), f, indent=1)
    return 0 if all(r["parity"] is not None and r["parity"] <= 1e-4 for r in rows.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
