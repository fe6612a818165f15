"""One source for op attributes: graphs/schema/mopt.fbs. The runtime's structs and FlatBuffers mapping are generated
from it (graphs/schema/gen_attributes.py) and the exporter writes attributes with the types it reads there, so a new
attribute is one schema edit plus its use."""
import os
import subprocess
import sys

import pytest

from mopt_export import schema

SCHEMA_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "graphs", "schema")


def generate(tmp_path, text):
    fbs = tmp_path / "mopt.fbs"
    fbs.write_text(text)
    out = tmp_path / "gen"
    subprocess.run([sys.executable, os.path.join(SCHEMA_DIR, "gen_attributes.py"), str(fbs), str(out)], check=True)
    return {name: (out / name).read_text() for name in ("op_attributes.h", "op_types.h", "fb_attributes.inc")}


def test_every_op_of_the_union_has_a_table_and_a_struct(tmp_path):
    s = schema.schema()
    ops = s.unions["OpAttributes"]
    assert "Conv2d" in ops and "DetectionOutput" in ops
    with open(os.path.join(SCHEMA_DIR, "mopt.fbs")) as f:
        gen = generate(tmp_path, f.read())
    for op in ops:
        assert op in s.tables
        assert f"case fb::OpAttributes::{op}:" in gen["fb_attributes.inc"]
        assert f"fb::Create{op}(fbb" in gen["fb_attributes.inc"]
    # Grouped members and shared structs, as the kernels use them.
    assert "struct Conv2dAttrs {" in gen["op_attributes.h"] and "  Padding pad;" in gen["op_attributes.h"]
    assert "FusedActivation act;" in gen["op_attributes.h"]
    assert gen["op_attributes.h"].count("struct ResizeAttrs {") == 1
    assert "std::vector<float> box_weights{10.f, 10.f, 5.f, 5.f};" in gen["op_attributes.h"]
    assert "enum class OpType : uint8_t {\n  Conv2d," in gen["op_types.h"]


def test_a_new_attribute_is_one_schema_edit(tmp_path):
    with open(os.path.join(SCHEMA_DIR, "mopt.fbs")) as f:
        text = f.read()
    old = "table MaskPool { epsilon: float = 1e-6; }"
    assert old in text
    gen = generate(tmp_path, text.replace(old, "table MaskPool { epsilon: float = 1e-6; temperature: float = 2.5; }"))
    assert "struct MaskPoolAttrs {\n  float epsilon = 1e-6f;\n  float temperature = 2.5f;\n};" in gen["op_attributes.h"]
    assert "r.temperature = a->temperature();" in gen["fb_attributes.inc"]
    assert "fb::CreateMaskPool(fbb, a.epsilon, a.temperature)" in gen["fb_attributes.inc"]


def test_the_exporter_types_attributes_from_the_schema():
    f = schema.op_fields("AnchorProposals")
    assert f["strides"].is_vector and f["strides"].element == "int"
    assert f["anchor_sizes"].element == "float"
    assert f["convention"].type == "BoxConvention"
    assert schema.op_fields("Slice")["begin"].element == "long"
    with pytest.raises(KeyError):
        schema.op_fields("NoSuchOp")


def test_unknown_syntax_in_a_table_is_an_error(tmp_path):
    with open(os.path.join(SCHEMA_DIR, "mopt.fbs")) as f:
        text = f.read()
    bad = text.replace("table MaskPool { epsilon: float = 1e-6; }", "table MaskPool { epsilon float; }")
    fbs = tmp_path / "bad.fbs"
    fbs.write_text(bad)
    r = subprocess.run([sys.executable, os.path.join(SCHEMA_DIR, "gen_attributes.py"), str(fbs), str(tmp_path / "g")],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "MaskPool" in r.stderr
