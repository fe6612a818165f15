"""mopt: Multi-Object Panoptic Tracking (PanopticTrackNet) on the CPU, from Python.

The C++ runtime's Model, Session and Pipeline, the evaluator of ``mopt eval``, the synthetic data
generator of ``mopt synth`` and the benchmark of ``mopt bench``, with NumPy arrays in and out
(docs/python.md)::

    import mopt
    model = mopt.Model.load("graphs/models/ptn_tiny_vkitti2.mopt")
    pipeline = mopt.Pipeline(model)
    frame = pipeline.step(mopt.read_image("rgb_00000.jpg"))   # H x W x 3 uint8, RGB
    frame.class_map, frame.track_map, frame.segments
"""
import json as _json
import os as _os

from . import _mopt
from ._mopt import (  # noqa: F401
    DEFAULT_SPIN_US,
    VOID_CLASS,
    Error,
    LidarFrame,
    Model,
    PanopticFrame,
    Pipeline,
    Session,
    __version__,
    compiler,
    git_revision,
    read_image,
    read_scan,
    synth,
)

# Shown as mopt.Model, mopt.Error, ... rather than mopt._mopt.Model in messages and help().
for _t in (Error, LidarFrame, Model, PanopticFrame, Pipeline, Session):
    _t.__module__ = "mopt"
del _t

__all__ = [
    "Error", "Model", "Session", "Pipeline", "PanopticFrame", "LidarFrame", "evaluate", "merge",
    "synth", "bench", "run", "read_image", "read_scan", "VOID_CLASS", "DEFAULT_SPIN_US",
    "__version__",
]


def evaluate(gt, pred, **options):
    """Evaluates predicted panoptic-tracking labels against ground truth, as ``mopt eval`` does.

    Returns the report ``mopt eval --json`` writes, as a dict (fractions, not percent): sPTQ, PTQ,
    PQ/SQ/RQ, IDS/sIDS, MOTSA/sMOTSA/MOTSP, mIoU, STQ, HOTA (DetA, AssA, LocA), IDF1, VPQ, on
    SemanticKITTI point clouds LSTQ, per class and per sequence (docs/eval.md).

    gt, pred: the ground-truth and prediction folders. Options (``mopt eval``'s, with ``_`` for
    ``-``): gt_format, pred_format ('vkitti2', 'mopt', 'kitti-mots-png', 'kitti-mots-txt',
    'semantickitti'), classes ('vkitti2', 'kitti-mots', 'semantickitti' or a JSON file),
    label_map, camera, missing ('error' or 'empty'), absent_as_zero, iou_threshold,
    iou_inclusive, ids ('last-matched' or 'consecutive'), mots_rules ('mopt' or 'kitti'), vpq
    (False: skip VPQ), vpq_stride, lstq_min_points, min_points, sequences (names: one shard),
    threads, json (also write the report to this file), partial (write this shard's statistics
    to this file, for merge), table (True: return (report, text table) instead), verbose (print
    the command's notes on stderr).

    Raises mopt.Error naming the file, frame or option. The GIL is released while it runs.
    """
    table = options.pop("table", False)
    report, text, _ = _mopt._evaluate(gt, pred, **options)
    report = _json.loads(report)
    return (report, text) if table else report


def merge(parts, table=False):
    """The report of several shards' partial statistics as one run over all their sequences.

    parts: paths of files written by ``evaluate(..., partial=PATH)`` or ``mopt eval --partial``,
    or their contents as dicts or JSON strings; no two may share a sequence. Returns what
    ``mopt eval --merge PARTS --json`` writes, as a dict ((report, text table) with table=True).
    """
    texts = []
    for i, p in enumerate(parts):
        if isinstance(p, dict):
            texts.append((f"<part {i}>", _json.dumps(p)))
        elif isinstance(p, str) and p.lstrip().startswith("{"):
            texts.append((f"<part {i}>", p))
        elif isinstance(p, (str, _os.PathLike)):
            path = _os.fspath(p)
            try:
                with open(path, "rb") as f:
                    texts.append((path, f.read().decode("utf-8")))
            except OSError:
                raise Error(f"{path}: cannot read the partial results file") from None
        else:
            raise TypeError(f"merge: parts[{i}] must be a path, a dict or a JSON string, not "
                            f"{type(p).__name__}")
    if not texts:
        raise ValueError("merge: parts is empty")
    report, text, _ = _mopt._merge(texts)
    report = _json.loads(report)
    return (report, text) if table else report


def bench(model, **options):
    """The latency of a graph with ``mopt bench``'s semantics, on random inputs in [-1, 1).

    model: a Model or a path (loaded with the defaults). Options: threads=0, spin_us,
    warmup=1, warmup_min_secs=0.5, runs=50, min_secs=1.0, max_secs=150.0 (0: no cap), seed=0,
    per_op=False, per_op_runs=5. Returns a dict with the keys of ``mopt bench --json``: model,
    kernels, winograd, threads, first_run_ms, runs, times_ms, latency_ms (min, median, mean,
    p90, p99, max, std), gflops_per_run, gflops_per_s, arena_bytes, and with per_op per_op
    (per node: index, name, op, shape, mean_ms, percent, gflops, bytes) and per_op_summary.
    """
    if not isinstance(model, Model):
        model = Model.load(_os.fspath(model))
    return _mopt._bench(model, **options)


def _stem_of(name):
    return _os.path.splitext(_os.path.basename(name))[0]


def run(model, input, output=None, *, tracker="embedding", preset="", params=None,
        resize="letterbox", threads=0, spin_us=DEFAULT_SPIN_US, camera=0, max_frames=None,
        on_error="stop", sequence_per_image=False, segments=True):
    """Runs panoptic tracking over any input ``mopt run`` takes; an iterator of (source, result).

    input: an image folder, an image, a video, a Virtual KITTI 2 scene or a folder of such
    sequences (each its own sequence for the tracker) for a camera graph; for a LiDAR graph KITTI
    scans (one .bin, a folder of them, a SemanticKITTI sequence or dataset root). Yields
    (source name, PanopticFrame) per camera frame and (scan path, LidarFrame) per scan.

    output: a folder; each frame's label is then written where ``mopt run`` writes it
    (byte-identical): <frame>.png (mopt label PNG; <sequence>/<frame>.png for a folder of
    sequences) and segments/<frame>.json, or sequences/<NN>/predictions/<scan>.label and
    sequences/<NN>/segments/<scan>.json. Overlays, KITTI-MOTS files and videos are not written
    (use ``mopt run`` for those).

    model: a Model or a path. tracker, preset, params, resize, threads, spin_us: as for
    Pipeline. camera: the Virtual KITTI 2 camera. max_frames: stop after this many frames.
    on_error: 'stop' (raise mopt.Error) or 'skip' an unreadable frame. sequence_per_image: each
    frame is its own sequence. segments: False: no segments JSON.
    """
    # TODO(runner): bind the lead's mopt::Runner (mopt/run.h) when it lands, so that `output`
    # gets every file `mopt run` writes (overlays, KITTI-MOTS, videos) from the same code.
    if on_error not in ("stop", "skip"):
        raise ValueError(f"run: on_error must be 'stop' or 'skip', not {on_error!r}")
    if not isinstance(model, Model):
        model = Model.load(_os.fspath(model))
    input = _os.fspath(input)
    pipeline = Pipeline(model, tracker=tracker, preset=preset, params=params or {}, resize=resize,
                        threads=threads, spin_us=spin_us)
    out = None if output is None else _os.fspath(output)
    if model.modality == "lidar":
        if not _mopt._is_scan_input(input):
            raise Error(f"{model.path} is a LiDAR graph; {input} holds no LiDAR scans (.bin)")
        return _run_lidar(pipeline, input, out, max_frames, on_error, segments)
    if _mopt._is_scan_input(input):
        raise Error(f"{input} holds LiDAR scans (.bin); {model.path} is a camera graph")
    return _run_camera(pipeline, input, out, camera, max_frames, on_error, sequence_per_image,
                       segments)


def _run_camera(pipeline, input, out, camera, max_frames, on_error, sequence_per_image, segments):
    sequences = _mopt._list_sequences(input, camera)
    if not sequences:
        sequences = [(None, input)]
    done = 0
    for name, path in sequences:
        pipeline.reset()
        source = _mopt._open_source(path, camera)
        seq_out = None
        if out is not None:
            seq_out = out if name is None else _os.path.join(out, name)
            _os.makedirs(seq_out, exist_ok=True)
            if segments:
                _os.makedirs(_os.path.join(seq_out, "segments"), exist_ok=True)
        first = True
        while max_frames is None or done < max_frames:
            f = source.next()
            if f is None:
                break
            index, number, fname, image, error = f
            if error:
                if on_error == "stop":
                    raise Error(error + " (use on_error='skip' to skip such frames)")
                continue
            if sequence_per_image and not first:
                pipeline.reset()
            first = False
            frame = pipeline.step(image, order="bgr")
            if seq_out is not None:
                stem = _mopt._output_stem(source.is_vkitti2, source.is_video,
                                          source.sequence if source.is_video else _stem_of(fname),
                                          number)
                frame.to_label_png(_os.path.join(seq_out, stem + ".png"))
                if segments:
                    _mopt._write_file(_os.path.join(seq_out, "segments", stem + ".json"),
                                      frame.to_segments_json(number, fname).encode())
            done += 1
            yield fname, frame


def _run_lidar(pipeline, input, out, max_frames, on_error, segments):
    done = 0
    for name, _dir, scans in _mopt._list_scan_sequences(input):
        pipeline.reset()
        seq_out = None
        if out is not None:
            seq_out = _os.path.join(out, "sequences", name)
            _os.makedirs(_os.path.join(seq_out, "predictions"), exist_ok=True)
            if segments:
                _os.makedirs(_os.path.join(seq_out, "segments"), exist_ok=True)
        for number, path, error in scans:
            if max_frames is not None and done >= max_frames:
                return
            try:
                if error:
                    raise Error(error)
                points = read_scan(path)
            except Error as e:
                if on_error == "stop":
                    raise Error(f"{e} (use on_error='skip' to skip such scans)") from None
                continue
            frame = pipeline.step(points)
            if seq_out is not None:
                stem = f"{number:06d}"
                frame.to_label(_os.path.join(seq_out, "predictions", stem + ".label"))
                if segments:
                    _mopt._write_file(_os.path.join(seq_out, "segments", stem + ".json"),
                                      frame.range_frame.to_segments_json(number, path).encode())
            done += 1
            yield path, frame
