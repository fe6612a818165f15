"""Rewrites a .mopt file so that every constant buffer carries its CRC-32 (for graphs written before
Buffer.crc32 existed): `python3 -m mopt_export.checksum IN.mopt OUT.mopt`. Tensors, nodes, attributes,
metadata and weights are copied unchanged through reader.read_graph and export.write_graph; the result runs
exactly as the input does. Refuses an input whose existing checksums do not match."""

import argparse
import os
import sys

from .config import ExportError
from .export import write_graph
from .reader import read_graph


def with_checksums(data: bytes) -> bytes:
    g = read_graph(data)
    for n in g["nodes"]:
        # The reader lists an absent vector attribute as [] and an absent table as None; both stay absent.
        for k, v in list(n["attrs"].items()):
            if v is None or (isinstance(v, list) and not v):
                del n["attrs"][k]
            elif not isinstance(v, (bool, int, float, str, list)):
                raise ExportError(f"node {n['name']}: attribute '{k}' is a table; not supported here")
    return write_graph(g)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python3 -m mopt_export.checksum", description=__doc__.split("\n\n")[0])
    p.add_argument("input")
    p.add_argument("output")
    a = p.parse_args(argv)
    try:
        with open(a.input, "rb") as f:
            out = with_checksums(f.read())
    except (OSError, ExportError) as e:
        print(f"checksum: {a.input}: {e}", file=sys.stderr)
        return 1
    tmp = f"{a.output}.tmp.{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(out)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, a.output)
    print(f"checksum: wrote {a.output} ({len(out)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
