"""Reads the tables, enums and unions of mopt.fbs: the one description of the op attributes that the runtime's
generated attribute code (gen_attributes.py) and the exporter's attribute writer (exporter/mopt_export/schema.py)
are both made from. Only the subset of the FlatBuffers grammar that mopt.fbs uses is understood; anything else in
a table body is an error rather than a silent skip."""
import re
from dataclasses import dataclass, field
from typing import Dict, List, Optional

SCALARS = {"bool", "byte", "ubyte", "short", "ushort", "int", "uint", "long", "ulong", "float", "double"}


@dataclass
class Field:
    name: str
    type: str                   # a scalar, an enum or table name, or "[elem]" for a vector
    default: Optional[str]      # as written in the schema; None if absent
    attrs: Dict[str, str]       # (key: "value") annotations
    comment: str = ""

    @property
    def is_vector(self):
        return self.type.startswith("[")

    @property
    def element(self):
        return self.type[1:-1] if self.is_vector else self.type


@dataclass
class Table:
    name: str
    fields: List[Field]
    attrs: Dict[str, str] = field(default_factory=dict)


@dataclass
class Enum:
    name: str
    base: str
    values: List[tuple]         # (name, int)


@dataclass
class Schema:
    tables: Dict[str, Table]
    enums: Dict[str, Enum]
    unions: Dict[str, List[str]]


_ATTRS = r"(?:\((?P<attrs>[^)]*)\))?"


def _parse_attrs(text):
    return {m.group(1): (m.group(2) or "").strip('"')
            for m in re.finditer(r'(\w+)\s*(?::\s*("[^"]*"|[^,\s]+))?', text or "")}


def _split_fields(body):
    """Yields (field text, comment) for each `name: type ...;` of a table body, with the comment of its line."""
    for line in body.split("\n"):
        code, _, comment = line.partition("//")
        for text in code.split(";"):
            if text.strip():
                yield text.strip(), comment.strip()
        if code.strip() and not code.strip().endswith(";"):
            raise ValueError(f"mopt.fbs: a table field line does not end in ';': {line.strip()}")


_FIELD = re.compile(r"(?P<name>\w+)\s*:\s*(?P<type>\[?\w+\]?)\s*(?:=\s*(?P<default>[^(\s]+))?\s*" + _ATTRS + r"\s*$")


def parse(text: str) -> Schema:
    tables, enums, unions = {}, {}, {}
    no_comments = re.sub(r"//[^\n]*", "", text)
    for m in re.finditer(r"\benum\s+(\w+)\s*:\s*(\w+)\s*\{([^}]*)\}", no_comments):
        values = []
        for item in filter(None, (v.strip() for v in m.group(3).split(","))):
            name, _, num = item.partition("=")
            values.append((name.strip(), int(num) if num.strip() else (values[-1][1] + 1 if values else 0)))
        enums[m.group(1)] = Enum(m.group(1), m.group(2), values)
    for m in re.finditer(r"\bunion\s+(\w+)\s*\{([^}]*)\}", no_comments):
        unions[m.group(1)] = [v.strip() for v in m.group(2).split(",") if v.strip()]
    # Tables with their comments kept (field docs); the body has no nested braces in this grammar.
    for m in re.finditer(r"^table\s+(\w+)\s*" + _ATTRS + r"\s*\{(?P<body>[^}]*)\}", text, re.M):
        fields = []
        for ftext, comment in _split_fields(m.group("body")):
            fm = _FIELD.match(ftext)
            if not fm:
                raise ValueError(f"mopt.fbs: table {m.group(1)}: cannot read field '{ftext}'")
            fields.append(Field(fm.group("name"), fm.group("type"), fm.group("default"), _parse_attrs(fm.group("attrs")),
                                comment))
        tables[m.group(1)] = Table(m.group(1), fields, _parse_attrs(m.group("attrs")))
    return Schema(tables, enums, unions)


def load(path):
    with open(path) as f:
        return parse(f.read())
