"""train_eval scores a graph with the real runtime; here on a KITTI-STEP layout (needs the built mopt program,
which ctest passes as MOPT_CLI)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from mopt_export import train_eval

MOPT = os.environ.get("MOPT_CLI")


def _export_cityscapes_tiny(path):
    subprocess.run([sys.executable, "-m", "mopt_export", "--arch", "tiny", "--classes", "cityscapes", "--size",
                    "128x64", "--random-seed", "0", "--out", str(path)], check=True, capture_output=True)


def _kitti_step_layout(root):
    rng = np.random.default_rng(0)
    for seq in ("0002", "0006"):
        for f in range(2):
            img = root / "images" / "val" / seq / f"{f:06d}.png"
            pan = root / "panoptic_maps" / "val" / seq / f"{f:06d}.png"
            img.parent.mkdir(parents=True, exist_ok=True)
            pan.parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)).save(img)
            m = np.zeros((64, 128, 3), np.uint8)         # road
            m[:20, :, 0] = 10                            # sky
            m[40:60, 10:30] = (13, 0, 1)                 # car, instance 1
            m[40:60, 60:66] = (11, 0, 1)                 # person, instance 1 (the same id, another object)
            m[0, 0] = (255, 0, 0)                        # void
            Image.fromarray(m).save(pan)


@pytest.mark.skipif(not MOPT, reason="MOPT_CLI (the built mopt program) is not set; ctest sets it")
def test_kitti_step_validation_is_scored_by_stq(tmp_path):
    root = tmp_path / "step"
    _kitti_step_layout(root)
    graph = tmp_path / "cs.mopt"
    _export_cityscapes_tiny(graph)
    s = train_eval.evaluate(MOPT, str(graph), str(root), str(tmp_path / "work"))
    assert s["modality"] == "kitti-step"
    assert s["frames"] == 4 and s["sequences"] == 2
    assert s["STQ"] is not None and 0 <= s["STQ"] <= 1
    assert sorted(s["per_sequence"]) == ["0002", "0006"]
    # The predictions are mopt run's, one folder per sequence, scored against panoptic_maps/val.
    assert (tmp_path / "work" / "pred" / "0002" / "000001.png").exists()
    report = json.load(open(tmp_path / "work" / "eval_all.json"))
    assert len(report["classes"]) == 19 and report["classes"][13]["thing"]
    assert not report["classes"][12]["thing"]  # KITTI-STEP tracks person and car only


def test_kitti_step_needs_images_beside_the_maps(tmp_path):
    (tmp_path / "panoptic_maps" / "val" / "0000").mkdir(parents=True)
    with pytest.raises(train_eval.ExportError, match="images/<split> beside panoptic_maps"):
        train_eval.find_eval_sequences(str(tmp_path))


@pytest.mark.skipif(not MOPT, reason="MOPT_CLI (the built mopt program) is not set; ctest sets it")
def test_the_python_module_and_the_program_give_the_same_summary(tmp_path):
    module_dir = os.path.join(os.path.dirname(MOPT), "python")
    if not os.path.isfile(os.path.join(module_dir, "mopt", "__init__.py")):
        pytest.skip(f"no mopt Python module in {module_dir}")
    root = tmp_path / "step"
    _kitti_step_layout(root)
    graph = tmp_path / "cs.mopt"
    _export_cityscapes_tiny(graph)
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = {}
    for name, path in (("module", here + os.pathsep + module_dir), ("program", here)):
        env = dict(os.environ, PYTHONPATH=path)
        code = ("import sys; from mopt_export import train_eval; print(train_eval._module() is not None); "
                "sys.exit(train_eval.main(sys.argv[1:]))")
        r = subprocess.run([sys.executable, "-c", code, "--mopt", MOPT, "--model", str(graph), "--data", str(root),
                            "--out", str(tmp_path / name)], env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        assert r.stdout.splitlines()[0] == str(name == "module")
        out[name] = json.load(open(tmp_path / name / "summary.json"))
    assert out["module"] == out["program"]


@pytest.mark.skipif(not MOPT, reason="MOPT_CLI (the built mopt program) is not set; ctest sets it")
def test_cityscapes_vps_validation_is_scored(tmp_path):
    root = tmp_path / "cityscapes_vps"
    img, pan = root / "val" / "img", root / "val" / "panoptic_video"
    img.mkdir(parents=True)
    pan.mkdir(parents=True)
    rng = np.random.default_rng(1)
    annotations = []
    for video in ("0001", "0002"):
        for frame in (0, 5):
            stem = f"{video}_{frame:04d}_frankfurt_000000_{frame:06d}"
            Image.fromarray(rng.integers(0, 255, (64, 128, 3), dtype=np.uint8)).save(img / (stem + "_leftImg8bit.png"))
            m = np.zeros((64, 128, 3), np.uint8)
            m[:, :] = (7, 0, 0)                           # road, segment 7
            m[40:60, 10:30] = (44, 1, 0)                  # a car, segment 300, the same through the video
            Image.fromarray(m).save(pan / (stem + "_gtFine_color.png"))
            annotations.append({"file_name": stem + "_gtFine_color.png", "image_id": stem, "segments_info": [
                {"id": 7, "category_id": 0, "iscrowd": 0}, {"id": 300, "category_id": 13, "iscrowd": 0}]})
    (root / "panoptic_gt_val_city_vps.json").write_text(json.dumps({"annotations": annotations, "images": []}))
    graph = tmp_path / "cs.mopt"
    _export_cityscapes_tiny(graph)
    s = train_eval.evaluate(MOPT, str(graph), str(root), str(tmp_path / "work"))
    assert s["modality"] == "cityscapes-vps"
    assert s["frames"] == 4 and s["sequences"] == 2
    assert s["STQ"] is not None
    assert (tmp_path / "work" / "pred" / "0002" / "0002_0005_frankfurt_000000_000005_leftImg8bit_000005.png").exists()
