"""Evaluate a graph with the real runtime: `mopt run` on every held-out scene, then `mopt eval --json` on all of
them and on each scene alone (for the ID switches per sequence).

    cd exporter
    /usr/bin/python3 -m mopt_export.train_eval --mopt ../build/mopt --model ../graphs/models/ptn_tiny_vkitti2.mopt \
        --data /tmp/synth/heldout --out /tmp/ptn_eval [--param distance_gate=4 ...]

LiDAR (SemanticKITTI layout: DATA/sequences/NN or NN/ with velodyne/ and labels/) is detected from the data:
`mopt run` on each sequence folder writes OUT/pred/sequences/NN/predictions/*.label, and `mopt eval` scores the
points (docs/lidar.md). KITTI-STEP (DATA/images/<split>/<seq>/ beside DATA/panoptic_maps/<split>/<seq>/; the
split `val`, else the only one) is run on its image folders and scored with `mopt eval --gt-format kitti-step`
(STQ, docs/eval.md). Cityscapes-VPS (DATA with val/img and val/panoptic_video, the JSON beside them) is run on
val/img (one sequence per video) and scored with `mopt eval --gt-format cityscapes-vps`.

Prints one JSON summary (sPTQ, PTQ, PQ, PQ_Th, PQ_St, mIoU, IDS per sequence, ...) and writes it to
OUT/summary.json. Where the mopt Python module can be imported (docs/python.md), runs and scores go through it
(mopt.run, mopt.evaluate: the same code, no processes or files to read back); else through the --mopt program.
"""
import argparse
import json
import os
import subprocess
import sys

from .config import ExportError
from .datasets import find_scenes, find_vps_root
from .lidar_data import find_sequences


def _module():
    """The mopt Python module where it can be imported (docs/python.md), else None: then the mopt program runs.
    (In a process that imported the FlatBuffers package `mopt.fb` alone, `mopt` has no run/evaluate.)"""
    try:
        import mopt
    except ImportError:
        return None
    return mopt if hasattr(mopt, "run") and hasattr(mopt, "evaluate") else None


def _mopt_run(mopt, model, input_dir, output, threads, tracker, preset, params):
    """`mopt run` without overlays or segments into `output` (replacing a previous run's labels)."""
    module = _module()
    if module is not None:
        kw = dict(overlays=False, segments=False, overwrite=True, threads=threads, tracker=tracker,
                  preset=preset or "", params={k: float(v) for k, v in (p.split("=", 1) for p in params)})
        try:
            for _ in module.run(model, input_dir, output, **kw):
                pass
        except (module.Error, ValueError, TypeError) as e:
            raise ExportError(f"mopt.run({input_dir}): {e}") from None
        return
    cmd = [mopt, "run", model, "--input", input_dir, "--output", output, "--threads", str(threads), "--tracker",
           tracker, "--progress", "none", "--no-overlay", "--no-segments",
           "--overwrite"]  # a re-evaluation into OUT must not score old frames
    if preset:
        cmd += ["--preset", preset]
    for p in params:
        cmd += ["--param", p]
    _run(cmd)


def _mopt_eval(mopt, gt, pred, json_path, threads, gt_format=None):
    """`mopt eval --json`: the report as a dict (also written to json_path)."""
    module = _module()
    if module is not None:
        kw = dict(threads=threads, json=json_path)
        if gt_format:
            kw["gt_format"] = gt_format
        try:
            return module.evaluate(gt, pred, **kw)
        except (module.Error, ValueError, TypeError) as e:
            raise ExportError(f"mopt.evaluate({gt}, {pred}): {e}") from None
    cmd = [mopt, "eval", "--gt", gt, "--pred", pred, "--json", json_path, "--threads", str(threads), "--quiet"]
    if gt_format:
        cmd += ["--gt-format", gt_format]
    _run(cmd)
    with open(json_path) as f:
        return json.load(f)


def _run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        raise ExportError(f"'{' '.join(cmd)}' failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    return r


def _pick(j):
    a, th, st = j["all"], j["things"], j["stuff"]
    return dict(sPTQ=a["sPTQ"], PTQ=a["PTQ"], PQ=a["PQ"], SQ=a["SQ"], RQ=a["RQ"], PQ_Th=j["PQ_Th"],
                PQ_St=j["PQ_St"], mIoU=a["mIoU"], sMOTSA=th["sMOTSA"], MOTSA=th["MOTSA"], IDS=a["IDS"],
                TP_Th=th["TP"], FP_Th=th["FP"], FN_Th=th["FN"], frames=j["frames"], sequences=j["sequences"],
                STQ=(j.get("STQ") or {}).get("STQ"), LSTQ=(j.get("LSTQ") or {}).get("LSTQ"))


def find_eval_sequences(root):
    """(modality, sequence folders): Virtual KITTI 2 <scene>/<variation> folders, else SemanticKITTI sequences."""
    if os.path.isdir(os.path.join(root, "panoptic_maps")):
        split = kitti_step_split(root)
        maps = os.path.join(root, "panoptic_maps", split)
        seqs = sorted(os.path.join(maps, d) for d in os.listdir(maps) if os.path.isdir(os.path.join(maps, d)))
        if not seqs:
            raise ExportError(f"'{maps}': no KITTI-STEP sequence folders")
        return "kitti-step", seqs
    vps = find_vps_root(root)
    if vps:
        split = os.path.join(vps, "val")
        if not os.path.isdir(os.path.join(split, "panoptic_video")) or not os.path.isdir(os.path.join(split, "img")):
            raise ExportError(f"'{vps}': Cityscapes-VPS validation needs val/img and val/panoptic_video")
        return "cityscapes-vps", [split]
    try:
        return "camera", find_scenes(root)
    except ExportError as cam_err:
        try:
            return "lidar", find_sequences(root)
        except ExportError:
            raise ExportError(f"{cam_err}; nor SemanticKITTI sequences (sequences/NN/velodyne)") from None


def kitti_step_split(root):
    """The KITTI-STEP split to score: val, else the only split of panoptic_maps/ that has images too."""
    maps = os.path.join(root, "panoptic_maps")
    splits = sorted(d for d in os.listdir(maps) if os.path.isdir(os.path.join(root, "images", d)))
    if "val" in splits:
        return "val"
    if len(splits) == 1:
        return splits[0]
    raise ExportError(f"'{root}': KITTI-STEP needs images/<split> beside panoptic_maps/<split>, with a 'val' "
                      f"split or a single one (found: {', '.join(splits) or 'none'})")


def _evaluate_kitti_step(mopt, model, root, out, seqs, params, threads, tracker, preset):
    split = kitti_step_split(root)
    pred_root = os.path.join(out, "pred")
    _mopt_run(mopt, model, os.path.join(root, "images", split), pred_root, threads, tracker, preset, params)
    # One sequence is written straight into OUT/pred (a folder of one sequence is that sequence).
    single = len(seqs) == 1

    def pred_of(seq):
        return pred_root if single else os.path.join(pred_root, os.path.basename(seq))

    js = os.path.join(out, "eval_all.json")
    summary = _pick(_mopt_eval(mopt, os.path.dirname(seqs[0]) if not single else seqs[0], pred_root, js, threads,
                               "kitti-step"))
    per_seq = {}
    for seq in seqs:
        jsn = os.path.join(out, "eval_" + os.path.basename(seq) + ".json")
        per_seq[os.path.basename(seq)] = _pick(_mopt_eval(mopt, seq, pred_of(seq), jsn, threads, "kitti-step"))
    return summary, per_seq


def evaluate(mopt, model, data, out, params=(), threads=1, tracker="embedding", preset=None):
    root = os.path.abspath(data)
    pred_root = os.path.join(out, "pred")
    modality, scenes = find_eval_sequences(root)
    if modality == "kitti-step":
        summary, per_seq = _evaluate_kitti_step(mopt, model, root, out, scenes, params, threads, tracker, preset)
        return _finish(summary, per_seq, params, tracker, modality)
    if modality == "cityscapes-vps":
        split = scenes[0]
        _mopt_run(mopt, model, os.path.join(split, "img"), pred_root, threads, tracker, preset, params)
        report = _mopt_eval(mopt, split, pred_root, os.path.join(out, "eval_all.json"), threads, "cityscapes-vps")
        summary = _pick(report)
        return _finish(summary, {"val": summary}, params, tracker, modality)

    def rel_of(scene):  # DATA may itself be one LiDAR sequence
        rel = os.path.relpath(scene, root)
        return os.path.basename(scene) if rel == "." else rel

    def pred_of(scene):  # LiDAR runs write OUT/pred/sequences/<name>/predictions
        if modality == "lidar":
            return os.path.join(pred_root, "sequences", os.path.basename(scene))
        return os.path.join(pred_root, rel_of(scene))

    for scene in scenes:
        # LiDAR: one run over DATA (every sequence its own for the tracker) into OUT/pred/sequences.
        if modality == "lidar" and scene is not scenes[0]:
            continue
        _mopt_run(mopt, model, root if modality == "lidar" else scene,
                  pred_root if modality == "lidar" else pred_of(scene), threads, tracker, preset, params)
    js = os.path.join(out, "eval_all.json")
    single = len(scenes) == 1 and os.path.relpath(scenes[0], root) == "."
    if modality == "lidar":
        all_gt, all_pred = (scenes[0], pred_of(scenes[0])) if single else (
            os.path.dirname(scenes[0]), os.path.join(pred_root, "sequences"))
    else:
        all_gt, all_pred = root, os.path.join(pred_root, rel_of(root)) if single else pred_root
    summary = _pick(_mopt_eval(mopt, all_gt, all_pred, js, threads))
    per_seq = {}
    for scene in scenes:
        rel = rel_of(scene)
        jsn = os.path.join(out, "eval_" + rel.replace(os.sep, "_") + ".json")
        per_seq[rel] = _pick(_mopt_eval(mopt, scene, pred_of(scene), jsn, threads))
    return _finish(summary, per_seq, params, tracker, modality)


def _finish(summary, per_seq, params, tracker, modality):
    summary["IDS_per_sequence"] = {k: v["IDS"] for k, v in per_seq.items()}
    summary["max_IDS_per_sequence"] = max(v["IDS"] for v in per_seq.values())
    summary["per_sequence"] = per_seq
    summary["params"] = list(params)
    summary["tracker"] = tracker
    summary["modality"] = modality
    return summary


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export.train_eval", description=__doc__.split("\n")[0])
    p.add_argument("--mopt", required=True, help="the built mopt program")
    p.add_argument("--model", required=True, help="graph (.mopt)")
    p.add_argument("--data", required=True, help="held-out scenes (Virtual KITTI 2 layout), LiDAR sequences "
                                                "(SemanticKITTI layout) or a KITTI-STEP root")
    p.add_argument("--out", required=True, help="work folder (predictions, eval JSON)")
    p.add_argument("--param", action="append", default=[], help="post-op override key=value for mopt run")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--tracker", default="embedding", choices=("embedding", "mask-iou"), help="mopt run --tracker")
    p.add_argument("--preset", help="mopt run --preset (paper: the MOPT paper's post-processing)")
    a = p.parse_args(argv)
    try:
        os.makedirs(a.out, exist_ok=True)
        s = evaluate(a.mopt, a.model, a.data, a.out, a.param, a.threads, a.tracker, a.preset)
    except ExportError as e:
        print(f"mopt_export.train_eval: error: {e}", file=sys.stderr)
        return 1
    brief = {k: v for k, v in s.items() if k != "per_sequence"}
    print(json.dumps(brief, indent=1))
    tmp = os.path.join(a.out, "summary.json.tmp")
    with open(tmp, "w") as f:
        json.dump(s, f, indent=1)
    os.replace(tmp, os.path.join(a.out, "summary.json"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
