"""The op tables of graphs/schema/mopt.fbs, read by the same parser that generates the runtime's attribute code
(graphs/schema/fbs_schema.py): the exporter writes each attribute with the type the schema gives it."""
import functools
import importlib.util
import os

_SCHEMA_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "graphs", "schema")


@functools.lru_cache(maxsize=None)
def schema():
    spec = importlib.util.spec_from_file_location("fbs_schema", os.path.join(_SCHEMA_DIR, "fbs_schema.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.load(os.path.join(_SCHEMA_DIR, "mopt.fbs"))


def op_fields(op):
    """{field name: schema field} of an op table; KeyError if the schema has no such op."""
    return {f.name: f for f in schema().tables[op].fields}
