"""mopt.Model, mopt.Session and mopt.Error on the shipped models."""
import json
import os
import shutil

import numpy as np
import pytest

import mopt
from conftest import CAMERA_MODEL, LIDAR_MODEL


def test_version():
    assert mopt.__version__ and mopt.__version__[0].isdigit()
    assert isinstance(mopt.git_revision, str)


def test_error_is_runtime_error():
    assert issubclass(mopt.Error, RuntimeError)


def test_model_metadata(camera_model, lidar_model):
    md = camera_model.metadata
    assert md["modality"] == "camera" and camera_model.modality == "camera"
    assert (md["image_width"], md["image_height"]) == (624, 188)
    assert md["num_stuff"] + md["num_thing"] == len(camera_model.classes)
    assert "u_s" in md["params"]
    assert lidar_model.metadata["modality"] == "lidar"
    assert camera_model.path == CAMERA_MODEL and "vkitti2" in camera_model.name
    assert repr(camera_model).startswith("<mopt.Model")


def test_model_classes_inputs_outputs(camera_model, lidar_model):
    classes = camera_model.classes
    assert [c["id"] for c in classes] == list(range(len(classes)))
    assert {"id", "name", "is_thing", "rgb"} <= set(classes[0])
    assert any(c["is_thing"] for c in classes) and len(classes[0]["rgb"]) == 3
    (inp,) = camera_model.inputs
    assert inp["name"] == "image" and inp["order"] == "RGB" and len(inp["shape"]) == 4
    names = [o["name"] for o in camera_model.outputs]
    assert "semantic_logits" in names and "embeddings" in names
    assert "projection" in lidar_model.inputs[0]


@pytest.mark.parametrize("path", [CAMERA_MODEL, LIDAR_MODEL])
def test_inspect_equals_cli(path, mopt_cli):
    got = mopt.Model.load(path).inspect()
    want = json.loads(mopt_cli("inspect", "--json", path))
    # The checksum timing differs between two loads, and the git revision between a module and a command
    # built after different configure runs (e.g. one target rebuilt alone).
    for j in (got, want):
        j["weights"].pop("ms")
        j["mopt_version"] = j["mopt_version"].split(" ")[0]
    assert got == want


def test_load_options(tmp_path):
    m = mopt.Model.load(CAMERA_MODEL, verify_weights=False, winograd=False)
    assert m.inspect()["weights"]["skipped"]
    m = mopt.Model.load(CAMERA_MODEL, isa="scalar")
    assert m.inspect()["kernels"] == "scalar"


def test_missing_file_names_it(tmp_path):
    path = str(tmp_path / "nope.mopt")
    with pytest.raises(mopt.Error, match="nope.mopt"):
        mopt.Model.load(path)


def test_corrupt_graph_names_the_file(tmp_path):
    data = bytearray(open(CAMERA_MODEL, "rb").read())
    bad = tmp_path / "corrupt.mopt"
    # A flipped byte in the weights: the checksum names the file and tensor.
    data[len(data) // 2] ^= 0xFF
    bad.write_bytes(bytes(data))
    with pytest.raises(mopt.Error, match="corrupt.mopt"):
        mopt.Model.load(str(bad))
    # Truncated: not a FlatBuffer at all.
    bad.write_bytes(open(CAMERA_MODEL, "rb").read()[:100])
    with pytest.raises(mopt.Error, match="corrupt.mopt"):
        mopt.Model.load(str(bad))


def test_session_run(camera_model):
    s = mopt.Session(camera_model, threads=1, spin_us=0)
    shape = camera_model.inputs[0]["shape"]
    x = np.random.default_rng(0).uniform(-1, 1, shape).astype(np.float32)
    out = s.run({"image": x})
    assert set(out) == {o["name"] for o in camera_model.outputs}
    sem = out["semantic_logits"]
    assert sem.dtype == np.float32 and sem.flags["OWNDATA"]
    assert list(sem.shape) == camera_model.outputs[0]["shape"]
    assert out["det_classes"].dtype == np.int32
    assert out["det_boxes"].shape[0] == out["det_scores"].shape[0] <= 100
    # Outputs are copies: a second run does not change the first one's arrays.
    before = sem.copy()
    out2 = s.run({"image": np.zeros(shape, np.float32)}, profile=True)
    assert np.array_equal(sem, before) and not np.array_equal(out2["semantic_logits"], before)
    again = s.run({"image": x})
    assert np.array_equal(again["semantic_logits"], before)
    prof = s.profile
    assert len(prof) == camera_model.inspect()["node_count"]
    assert {"name", "op", "output_shape", "start_ms", "ms", "flops", "bytes"} <= set(prof[0])
    assert sum(p["ms"] for p in prof) > 0


def test_session_bad_inputs(camera_model):
    s = mopt.Session(camera_model, threads=1)
    shape = camera_model.inputs[0]["shape"]
    with pytest.raises(TypeError, match=r"inputs\['image'\].*float64"):
        s.run({"image": np.zeros(shape)})
    with pytest.raises(ValueError, match=r"inputs\['image'\].*shape"):
        s.run({"image": np.zeros((1, 2, 3), np.float32)})
    with pytest.raises(ValueError, match=r"inputs\['image'\].*missing"):
        s.run({})
    with pytest.raises(ValueError, match=r"inputs\['bogus'\]"):
        s.run({"image": np.zeros(shape, np.float32), "bogus": np.zeros(1, np.float32)})
    f = np.zeros(shape[::-1], np.float32).T
    with pytest.raises(ValueError, match=r"inputs\['image'\].*C-contiguous"):
        s.run({"image": f})
    with pytest.raises(TypeError, match="dict"):
        s.run([1, 2])
    with pytest.raises(ValueError, match="threads"):
        mopt.Session(camera_model, threads=-1)
