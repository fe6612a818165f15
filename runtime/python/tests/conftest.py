"""Fixtures of the mopt module's tests: the shipped models, synthetic data made by `mopt synth` and the
outputs `mopt run` writes for it, each made once per session.

Environment: MOPT_CLI (the `mopt` program; default <repo>/build/mopt) and PYTHONPATH with the built package
(<build>/python), as tests/python_module.cmake sets them.
"""
import json
import os
import subprocess

import pytest

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
CAMERA_MODEL = os.path.join(REPO, "graphs", "models", "ptn_tiny_vkitti2.mopt")
LIDAR_MODEL = os.path.join(REPO, "graphs", "models", "ptn_tiny_semantickitti.mopt")


def cli_path():
    return os.environ.get("MOPT_CLI", os.path.join(REPO, "build", "mopt"))


def cli(*args, **kw):
    """Runs `mopt ARGS`; returns stdout, fails the test with stderr when it fails."""
    r = subprocess.run([cli_path(), *map(str, args)], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        pytest.fail(f"mopt {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr}")
    return r.stdout


@pytest.fixture(scope="session")
def mopt_cli():
    return cli


@pytest.fixture(scope="session")
def camera_model():
    import mopt
    return mopt.Model.load(CAMERA_MODEL)


@pytest.fixture(scope="session")
def lidar_model():
    import mopt
    return mopt.Model.load(LIDAR_MODEL)


@pytest.fixture(scope="session")
def camera_data(tmp_path_factory):
    """Two synthetic sequences of 4 frames (1242x375 JPEG, the model letterboxes them), `mopt run` on the
    first one (out/) and on the folder of both (out_all/), `mopt eval --json` on the run."""
    d = tmp_path_factory.mktemp("camera")
    cli("synth", "--out", d / "ds", "--sequences", "2", "--frames", "4", "--seed", "1000")
    scene = d / "ds" / "Scene01" / "clone"
    cli("run", CAMERA_MODEL, "--input", scene, "--output", d / "out", "--progress", "none", "--no-overlay")
    cli("run", CAMERA_MODEL, "--input", d / "ds", "--output", d / "out_all", "--progress", "none",
        "--no-overlay")
    cli("eval", "--gt", d / "ds", "--pred", d / "out_all", "--json", d / "eval.json", "--quiet")
    frames = sorted((scene / "frames" / "rgb" / "Camera_0").glob("rgb_*.jpg"))
    return {"dir": d, "ds": d / "ds", "scene": scene, "frames": frames, "out": d / "out",
            "out_all": d / "out_all", "eval": json.loads((d / "eval.json").read_text())}


@pytest.fixture(scope="session")
def lidar_data(tmp_path_factory):
    """A synthetic SemanticKITTI sequence of 3 scans and what `mopt run` writes for it."""
    d = tmp_path_factory.mktemp("lidar")
    cli("synth", "--lidar", "--out", d / "ds", "--frames", "3", "--seed", "4")
    seq = d / "ds" / "sequences" / "00"
    cli("run", LIDAR_MODEL, "--input", seq, "--output", d / "out", "--progress", "none", "--no-overlay")
    scans = sorted((seq / "velodyne").glob("*.bin"))
    return {"dir": d, "ds": d / "ds", "seq": seq, "scans": scans, "out": d / "out",
            "labels": d / "out" / "sequences" / "00" / "predictions"}
