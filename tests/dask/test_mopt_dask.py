"""scripts/mopt_dask.py on a LocalCluster of 2 workers: the merged figures equal a single-machine run's, and a
sequence that fails twice is reported without losing the others. Run by ctest (tests/dask.cmake) with MOPT_CLI set.
"""
import json
import os
import shutil
import subprocess
import sys

import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
MOPT = os.environ.get("MOPT_CLI", os.path.join(ROOT, "build", "mopt"))
MODEL = os.path.join(ROOT, "graphs", "models", "ptn_tiny_semantickitti.mopt")
SCRIPT = os.path.join(ROOT, "scripts", "mopt_dask.py")

pytest.importorskip("distributed")


def metrics(path):
    with open(path) as f:
        j = json.load(f)
    j.pop("info")
    return json.dumps(j, sort_keys=True)


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    d = tmp_path_factory.mktemp("dask")
    p = run([MOPT, "synth", "--lidar", "--out", str(d / "data"), "--sequences", "3", "--frames", "3", "--seed", "41"])
    assert p.returncode == 0, p.stderr
    return d


def test_local_cluster_matches_a_single_machine_run(dataset):
    d = dataset
    data = d / "data"
    # The single-machine reference: one run over every sequence, one evaluation.
    p = run([MOPT, "run", MODEL, "--input", str(data / "sequences"), "--output", str(d / "single"), "--threads", "1",
             "--progress", "none", "--no-overlay"])
    assert p.returncode == 0, p.stderr
    p = run([MOPT, "eval", "--gt", str(data / "sequences"), "--pred", str(d / "single" / "sequences"), "--json",
             str(d / "single.json"), "--quiet"])
    assert p.returncode == 0, p.stderr
    p = run([sys.executable, SCRIPT, "--scheduler", "local", "--workers", "2", "--model", MODEL, "--input", str(data),
             "--output", str(d / "dask"), "--gt", str(data), "--mopt", MOPT,
             "--run-arg=--no-overlay"])
    assert p.returncode == 0, p.stderr + p.stdout
    assert "3 of 3 sequences done" in p.stderr
    assert "sPTQ" in p.stdout and "HOTA" in p.stdout
    assert sorted(os.listdir(d / "dask" / "partials")) == ["00.json", "01.json", "02.json"]
    assert metrics(d / "dask" / "eval.json") == metrics(d / "single.json")
    # The same through the mopt binary on every worker (--cli; what a worker without the Python module does),
    # and the same label files either way.
    p = run([sys.executable, SCRIPT, "--scheduler", "local", "--workers", "2", "--model", MODEL, "--input", str(data),
             "--output", str(d / "dask-cli"), "--gt", str(data), "--mopt", MOPT, "--cli", "--run-arg=--no-overlay"])
    assert p.returncode == 0, p.stderr + p.stdout
    assert metrics(d / "dask-cli" / "eval.json") == metrics(d / "single.json")
    for seq in ("00", "01", "02"):
        a = d / "dask" / "tasks" / seq / "sequences" / seq / "predictions"
        b = d / "dask-cli" / "tasks" / seq / "sequences" / seq / "predictions"
        assert sorted(os.listdir(a)) == sorted(os.listdir(b)) and len(os.listdir(a)) == 3
        for f in os.listdir(a):
            assert (a / f).read_bytes() == (b / f).read_bytes()


def test_run_arguments_map_to_the_python_module():
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    import mopt_dask
    assert mopt_dask.run_options(["--threads", "2", "--no-overlay", "--param", "u_a=32", "--tracker=mask-iou"]) == {
        "threads": 2, "overlays": False, "params": {"u_a": 32.0}, "tracker": "mask-iou"}
    assert mopt_dask.run_options(["--video", "x.avi"]) is None  # no mapping: the task calls the binary


def test_a_sequence_that_fails_twice_is_reported_and_the_rest_merged(dataset):
    d = dataset
    bad = d / "bad"
    shutil.copytree(d / "data", bad)
    scan = bad / "sequences" / "01" / "velodyne" / "000001.bin"
    with open(scan, "r+b") as f:
        f.truncate(os.path.getsize(scan) - 6)  # not a multiple of 16 bytes
    p = run([sys.executable, SCRIPT, "--scheduler", "local", "--workers", "2", "--model", MODEL, "--input", str(bad),
             "--output", str(d / "bad-out"), "--gt", str(bad), "--mopt", MOPT])
    assert p.returncode == 1, p.stderr
    assert "01: failed twice" in p.stderr and "000001.bin" in p.stderr
    assert "2 of 3 sequences done; failed: 01" in p.stderr
    with open(d / "bad-out" / "eval.json") as f:
        j = json.load(f)
    assert j["sequences"] == 2 and j["frames"] == 6
