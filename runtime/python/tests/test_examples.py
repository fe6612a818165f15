"""examples/python/: the camera, LiDAR and evaluation examples run and write what they say."""
import os
import re
import subprocess
import sys

from conftest import CAMERA_MODEL, LIDAR_MODEL, REPO

EXAMPLES = os.path.join(REPO, "examples", "python")


def example(name, *args):
    r = subprocess.run([sys.executable, os.path.join(EXAMPLES, name), *map(str, args)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, f"{name} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}"
    return r.stdout


def test_camera_example(camera_data, tmp_path):
    out = example("camera.py", CAMERA_MODEL, tmp_path, *camera_data["frames"][:2])
    assert re.search(r"rgb_00001.jpg: \d+ segments, [1-9]\d* tracks", out), out
    assert re.search(r"track +[1-9]\d* (Car|Van|Truck)", out), out
    # The example's label PNGs are those of `mopt run` (same frames from the start of the sequence; a Virtual
    # KITTI 2 scene's outputs are named by frame number).
    for f in camera_data["frames"][:2]:
        want = camera_data["out"] / f"{int(f.stem[4:]):06d}.png"
        assert (tmp_path / f"{f.stem}.png").read_bytes() == want.read_bytes()


def test_lidar_example(lidar_data, tmp_path):
    out = example("lidar.py", LIDAR_MODEL, tmp_path, *lidar_data["scans"])
    assert re.search(r"000002.bin: \d+ points, [1-9]\d* tracks", out), out
    assert re.search(r"track +[1-9]\d* +(car|person|truck|bicyclist)", out), out
    for scan in lidar_data["scans"]:
        label = scan.stem + ".label"
        assert (tmp_path / label).read_bytes() == (lidar_data["labels"] / label).read_bytes()


def test_evaluate_example(tmp_path):
    out = example("evaluate.py", CAMERA_MODEL, tmp_path, 3)
    assert "frames 3, sequences 1" in out, out
    assert re.search(r"PQ 0\.\d{3} .*sPTQ 0\.\d{3}", out), out
    assert re.search(r"HOTA 0\.\d{3}", out), out
