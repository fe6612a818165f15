"""Finds the FlatBuffers Python code generated from graphs/schema/mopt.fbs (namespace mopt.fb).

Order: $MOPT_FB_PYTHON, then <repo>/build/generated/python, then `flatc --python` into exporter/.generated/.
"""
import importlib
import os
import shutil
import subprocess
import sys

from .config import ExportError

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SCHEMA = os.path.join(REPO, "graphs", "schema", "mopt.fbs")
_LOCAL = os.path.join(REPO, "exporter", ".generated")


def _has_code(d):
    return os.path.isfile(os.path.join(d, "mopt", "fb", "Graph.py"))


def _stale(d):
    # Regenerate our own copy when the schema is newer than it.
    g = os.path.join(d, "mopt", "fb", "Graph.py")
    return os.path.getmtime(SCHEMA) > os.path.getmtime(g)


def generated_dir():
    env = os.environ.get("MOPT_FB_PYTHON")
    if env:
        if not _has_code(env):
            raise ExportError(f"MOPT_FB_PYTHON={env}: no mopt/fb/Graph.py there (run flatc --python on "
                              f"{SCHEMA})")
        return env
    build = os.path.join(REPO, "build", "generated", "python")
    if _has_code(build):
        return build
    if _has_code(_LOCAL) and not _stale(_LOCAL):
        return _LOCAL
    flatc = shutil.which("flatc")
    if flatc is None:
        raise ExportError("no generated FlatBuffers Python code found and flatc is not installed "
                          "(set MOPT_FB_PYTHON or build the project first)")
    tmp = _LOCAL + ".tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    os.makedirs(tmp)
    r = subprocess.run([flatc, "--python", "-o", tmp, SCHEMA], capture_output=True, text=True)
    if r.returncode != 0:
        raise ExportError(f"flatc --python {SCHEMA} failed: {r.stderr.strip()}")
    shutil.rmtree(_LOCAL, ignore_errors=True)
    os.replace(tmp, _LOCAL)
    return _LOCAL


_mods = {}


def fbmod(name):
    """The generated module mopt.fb.<name> (e.g. 'Graph', 'Conv2d', 'Activation')."""
    if name not in _mods:
        d = generated_dir()
        if d not in sys.path:
            sys.path.insert(0, d)
        try:
            _mods[name] = importlib.import_module(f"mopt.fb.{name}")
        except ImportError as e:
            raise ExportError(f"generated FlatBuffers code in {d}: cannot import mopt.fb.{name}: {e}") from None
    return _mods[name]


def enum(enum_name, value_name):
    cls = getattr(fbmod(enum_name), enum_name)
    # flatc renames Python keywords (None -> None_).
    for n in (value_name, value_name + "_"):
        if hasattr(cls, n):
            return getattr(cls, n)
    raise ExportError(f"schema: enum {enum_name} has no value '{value_name}'")
