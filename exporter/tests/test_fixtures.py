"""Golden fixtures: the command's output, and that the committed tiny fixtures match the current code."""
import json
import os
import tempfile

import numpy as np

from mopt_export import model as M
from mopt_export.__main__ import config_from_args
from mopt_export.fixtures import main as fixtures_main
from mopt_export.reader import read_graph

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
COMMITTED = os.path.join(REPO, "tests", "fixtures", "tiny")
# The command that wrote tests/fixtures/tiny (docs/exporter.md).
TINY_ARGS = ["--arch", "tiny", "--classes", "vkitti2", "--size", "120x60", "--max-det", "20", "--random-seed", "0",
             "--input-seed", "0"]


def test_fixtures_command_writes_graph_outputs_as_nhwc_npy():
    out = tempfile.mkdtemp()
    assert fixtures_main(TINY_ARGS + ["--out", out]) == 0
    man = json.load(open(os.path.join(out, "manifest.json")))
    g = read_graph(os.path.join(out, "graph.mopt"))
    names = [g["tensors"][i]["name"] for i in g["outputs"]]
    assert set(man["tensors"]) == set(names) | {"image"}
    assert len(names) == 9 + 4 + 2 + 6
    decl = {t["name"]: t for t in g["tensors"]}
    for n in names + ["image"]:
        a = np.load(os.path.join(out, n + ".npy"))
        assert list(a.shape) == man["tensors"][n]["shape"]
        t = decl[n]
        fixed = [d for i, d in enumerate(t["shape"]) if i != t["variable_dim"]]
        assert [d for i, d in enumerate(a.shape) if i != t["variable_dim"]] == fixed, n
        assert a.dtype == (np.int32 if n == "det_classes" else np.float32)
    assert np.load(os.path.join(out, "semantic_logits.npy")).shape == (1, 60, 120, 14)
    assert np.load(os.path.join(out, "image.npy")).shape == (1, 64, 128, 3)
    assert man["config"]["arch"] == "tiny" and man["input_seed"] == 0


def test_committed_tiny_fixtures_are_current():
    """Regenerating with the documented command gives the committed values (the C++ parity test reads them)."""
    out = tempfile.mkdtemp()
    assert fixtures_main(TINY_ARGS + ["--out", out]) == 0
    man = json.load(open(os.path.join(COMMITTED, "manifest.json")))
    for n, info in man["tensors"].items():
        a = np.load(os.path.join(COMMITTED, n + ".npy"))
        b = np.load(os.path.join(out, n + ".npy"))
        assert a.shape == b.shape, n
        scale = max(1.0, float(np.abs(a).max()) if a.size else 1.0)
        # 1e-4: torch's BLAS backend changes the summation order (the fixtures were written with the reference
        # BLAS; OpenBLAS, which scripts/setup.sh installs, differs by up to 4.4e-5 on mask_logits of scale 3.2).
        assert np.abs(a.astype(np.float64) - b).max(initial=0) <= 1e-4 * scale, n
    ga, gb = read_graph(os.path.join(COMMITTED, "graph.mopt")), read_graph(os.path.join(out, "graph.mopt"))
    assert [t["name"] for t in ga["tensors"]] == [t["name"] for t in gb["tensors"]]
    assert [n["attrs"] for n in ga["nodes"]] == [n["attrs"] for n in gb["nodes"]]
    for x, y in zip(ga["buffers"], gb["buffers"]):
        # The random-init calibration runs the model, so the weights also carry the BLAS rounding (1.4e-6 here).
        np.testing.assert_allclose(x.view(np.float32), y.view(np.float32), rtol=1e-4, atol=1e-5)
    assert os.path.getsize(os.path.join(COMMITTED, "graph.mopt")) < 2 << 20
    total = sum(os.path.getsize(os.path.join(COMMITTED, f)) for f in os.listdir(COMMITTED) if f.endswith(".npy"))
    assert total < 3 << 20


def test_model_is_rebuilt_from_the_same_arguments():
    import argparse
    from mopt_export.__main__ import add_model_args
    p = argparse.ArgumentParser()
    add_model_args(p)
    cfg = config_from_args(p.parse_args(TINY_ARGS[:-2]))
    a, b = M.build_model(cfg, 0), M.build_model(cfg, 0)
    for (k, v), w in zip(a.state_dict().items(), b.state_dict().values()):
        assert np.array_equal(v.numpy(), w.numpy()), k
