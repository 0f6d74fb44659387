#!/usr/bin/env python3
"""protogen: generates the protocol code of both sides from protocol/messages.toml.

Writes firmware/src/proto/cnp_messages.[ch] (C for the firmware), host/curlnav/protocol/messages.py
(Python for the host) and the worked examples in protocol/SPEC.md (from protocol/vectors/).
`--check` writes nothing and fails when any of those files differs from what it would write.
`--c-vectors OUT` writes the shared test vectors as a C include for the native C tests.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
TOML_PATH = ROOT / "protocol" / "messages.toml"
C_HEADER = ROOT / "firmware" / "src" / "proto" / "cnp_messages.h"
C_SOURCE = ROOT / "firmware" / "src" / "proto" / "cnp_messages.c"
PY_MODULE = ROOT / "host" / "curlnav" / "protocol" / "messages.py"
SPEC = ROOT / "protocol" / "SPEC.md"
VECTORS = ROOT / "protocol" / "vectors"

# type name -> (C type, struct format char, size, min, max)
TYPES = {
    "u8": ("uint8_t", "B", 1, 0, 0xFF),
    "i8": ("int8_t", "b", 1, -0x80, 0x7F),
    "u16": ("uint16_t", "H", 2, 0, 0xFFFF),
    "i16": ("int16_t", "h", 2, -0x8000, 0x7FFF),
    "u32": ("uint32_t", "I", 4, 0, 0xFFFFFFFF),
    "i32": ("int32_t", "i", 4, -0x80000000, 0x7FFFFFFF),
}

EXAMPLES_BEGIN = "<!-- BEGIN GENERATED EXAMPLES (tools/protogen.py) -->"
EXAMPLES_END = "<!-- END GENERATED EXAMPLES -->"
REFERENCE_BEGIN = "<!-- BEGIN GENERATED REFERENCE (tools/protogen.py) -->"
REFERENCE_END = "<!-- END GENERATED REFERENCE -->"


class SchemaError(Exception):
    """messages.toml breaks a rule of the schema."""


@dataclass
class Field:
    name: str
    type: str
    lo: int
    hi: int
    also: int | None = None
    scale: str = ""
    units: str = ""
    enum: str = ""
    flags: str = ""
    doc: str = ""

    @property
    def size(self) -> int:
        return TYPES[self.type][2]

    @property
    def ctype(self) -> str:
        return TYPES[self.type][0]

    @property
    def restricted(self) -> bool:
        """True when some values of the wire type are invalid for this field."""
        t = TYPES[self.type]
        return bool(self.enum) or self.lo != t[3] or self.hi != t[4]


@dataclass
class Message:
    name: str
    id: int
    direction: str
    doc: str
    fields: list[Field] = field(default_factory=list)

    @property
    def length(self) -> int:
        return sum(f.size for f in self.fields)

    @property
    def lower(self) -> str:
        return self.name.lower()

    @property
    def pyclass(self) -> str:
        return "".join(part.capitalize() for part in self.name.split("_"))

    @property
    def fmt(self) -> str:
        return "<" + "".join(TYPES[f.type][1] for f in self.fields)


@dataclass
class Schema:
    version: int
    max_payload: int
    header_len: int
    crc_len: int
    enums: dict[str, dict]
    flags: dict[str, dict]
    messages: list[Message]


def load_schema(path: Path = TOML_PATH) -> Schema:
    raw = tomllib.loads(path.read_text())
    proto = raw["protocol"]
    enums = raw.get("enums", {})
    flags = raw.get("flags", {})
    messages = []
    seen_ids: dict[int, str] = {}
    for m in raw["message"]:
        msg = Message(m["name"], m["id"], m["direction"], m.get("doc", ""))
        if not re.fullmatch(r"[A-Z][A-Z0-9_]*", msg.name):
            raise SchemaError(f"message name {msg.name!r}: use UPPER_SNAKE_CASE")
        if msg.id in seen_ids:
            raise SchemaError(f"message {msg.name}: id 0x{msg.id:02X} already used by {seen_ids[msg.id]}")
        seen_ids[msg.id] = msg.name
        if msg.direction == "host_to_fw" and not 0x01 <= msg.id <= 0x3F:
            raise SchemaError(f"message {msg.name}: host-to-firmware ids are 0x01..0x3F")
        if msg.direction == "fw_to_host" and not 0x80 <= msg.id <= 0xBF:
            raise SchemaError(f"message {msg.name}: firmware-to-host ids are 0x80..0xBF")
        if msg.direction not in ("host_to_fw", "fw_to_host"):
            raise SchemaError(f"message {msg.name}: direction must be host_to_fw or fw_to_host")
        for f in m["fields"]:
            if f["type"] not in TYPES:
                raise SchemaError(f"{msg.name}.{f['name']}: unknown type {f['type']!r}")
            t = TYPES[f["type"]]
            fld = Field(
                name=f["name"],
                type=f["type"],
                lo=f.get("min", t[3]),
                hi=f.get("max", t[4]),
                also=f.get("also"),
                scale=f.get("scale", ""),
                units=f.get("units", ""),
                enum=f.get("enum", ""),
                flags=f.get("flags", ""),
                doc=f.get("doc", ""),
            )
            if not t[3] <= fld.lo <= fld.hi <= t[4]:
                raise SchemaError(f"{msg.name}.{fld.name}: range {fld.lo}..{fld.hi} does not fit {fld.type}")
            if fld.enum and fld.enum not in enums:
                raise SchemaError(f"{msg.name}.{fld.name}: no enum table {fld.enum!r}")
            if fld.flags and fld.flags not in flags:
                raise SchemaError(f"{msg.name}.{fld.name}: no flags table {fld.flags!r}")
            msg.fields.append(fld)
        if msg.length > proto["max_payload"]:
            raise SchemaError(f"message {msg.name}: payload {msg.length} > max {proto['max_payload']}")
        messages.append(msg)
    return Schema(proto["version"], proto["max_payload"], proto["header_len"], proto["crc_len"], enums, flags, messages)


# ---- C -----------------------------------------------------------------------------------


def c_valid_expr(f: Field, schema: Schema) -> str | None:
    """The C condition under which m->field is valid, or None when every value is."""
    ref = f"m->{f.name}"
    if f.enum:
        values = sorted(schema.enums[f.enum]["values"].values())
        return "(" + " || ".join(f"{ref} == {v}" for v in values) + ")"
    if not f.restricted:
        return None
    t = TYPES[f.type]
    parts = []
    if f.lo != t[3]:
        parts.append(f"{ref} >= {f.lo}")
    if f.hi != t[4]:
        parts.append(f"{ref} <= {f.hi}")
    cond = " && ".join(parts)
    if f.also is not None:
        cond = f"({ref} == {f.also} || ({cond}))"
    else:
        cond = f"({cond})"
    return cond


def gen_c_header(schema: Schema) -> str:
    out = [
        "/* cnp_messages.h: curlnav protocol messages (ids, lengths, structs, pack/unpack).",
        " * Generated by tools/protogen.py from protocol/messages.toml: edit the TOML, not this file. */",
        "#ifndef CNP_MESSAGES_H",
        "#define CNP_MESSAGES_H",
        "",
        "#include <stdbool.h>",
        "#include <stdint.h>",
        "",
        "#ifdef __cplusplus",
        'extern "C" {',
        "#endif",
        "",
        f"#define CNP_PROTOCOL_VERSION {schema.version}",
        f"#define CNP_MAX_PAYLOAD {schema.max_payload}",
        f"#define CNP_HEADER_LEN {schema.header_len}",
        f"#define CNP_CRC_LEN {schema.crc_len}",
        "",
    ]
    for name, table in schema.enums.items():
        out.append(f"/* {name}: {table.get('doc', '')} */")
        for vname, value in table["values"].items():
            out.append(f"#define CNP_{name.upper()}_{vname.upper()} {value}")
        out.append("")
    for name, table in schema.flags.items():
        out.append(f"/* {name} bits: {table.get('doc', '')} */")
        for bname, bit in table["bits"].items():
            out.append(f"#define CNP_{name.upper()}_{bname.upper()} (1u << {bit})")
        out.append("")
    out.append("/* Message ids. */")
    for m in schema.messages:
        out.append(f"#define CNP_MSG_{m.name} 0x{m.id:02X}")
    out.append("")
    out.append("/* Payload lengths in bytes. */")
    for m in schema.messages:
        out.append(f"#define CNP_{m.name}_LEN {m.length}")
    out.append("")
    for m in schema.messages:
        out.append(f"/* {m.name} (0x{m.id:02X}, {m.direction.replace('_', ' ')}): {m.doc} */")
        for f in m.fields:
            if f.restricted and not f.enum:
                out.append(f"#define CNP_{m.name}_{f.name.upper()}_MIN ({f.lo})")
                out.append(f"#define CNP_{m.name}_{f.name.upper()}_MAX ({f.hi})")
        out.append("typedef struct {")
        if not m.fields:
            out.append("    uint8_t none; /* no fields: C needs a member */")
        for f in m.fields:
            notes = ", ".join(
                x for x in (f.scale, f.units, f.enum and f"enum {f.enum}", f.flags and f"flags {f.flags}", f.doc) if x
            )
            out.append(f"    {f.ctype} {f.name};" + (f" /* {notes} */" if notes else ""))
        out.append(f"}} cnp_{m.lower}_t;")
        out.append(f"uint8_t cnp_{m.lower}_pack(const cnp_{m.lower}_t *m, uint8_t *buf);")
        out.append(f"bool cnp_{m.lower}_unpack(const uint8_t *p, uint8_t len, cnp_{m.lower}_t *m);")
        out.append(f"bool cnp_{m.lower}_valid(const cnp_{m.lower}_t *m);")
        out.append("")
    out += [
        "/* Payload length of a message id, or -1 for an id this protocol version does not define. */",
        "int8_t cnp_msg_len(uint8_t msg_id);",
        "",
        "#ifdef __cplusplus",
        "}",
        "#endif",
        "",
        "#endif /* CNP_MESSAGES_H */",
        "",
    ]
    return "\n".join(out)


def gen_c_source(schema: Schema) -> str:
    out = [
        "/* cnp_messages.c: pack/unpack/range checks of every curlnav protocol message.",
        " * Generated by tools/protogen.py from protocol/messages.toml: edit the TOML, not this file. */",
        '#include "cnp_messages.h"',
        "",
        "#include <string.h>",
        "",
        "/* avr-gcc aligns everything to one byte and is little-endian, so on the UNO a message struct",
        " * is byte for byte its payload and pack/unpack are one memcpy (less than half the flash of",
        " * field-by-field code). Elsewhere padding and byte order differ: go field by field. */",
        "#if defined(__AVR__)",
        "#define CNP_WIRE_IS_STRUCT 1",
        "#else",
        "#define CNP_WIRE_IS_STRUCT 0",
        "#endif",
        "",
        "#if CNP_WIRE_IS_STRUCT",
        "/* The memcpy path is only right while every struct is exactly its payload. */",
    ]
    for m in schema.messages:
        if m.fields:
            out.append(
                f"typedef char cnp_{m.lower}_is_wire_layout[sizeof(cnp_{m.lower}_t) == CNP_{m.name}_LEN ? 1 : -1];"
            )
    out += [
        "#else",
        "/* Little-endian on the wire regardless of the host, hence byte by byte. */",
        "static void put_u8(uint8_t *b, uint8_t v) { b[0] = v; }",
        "static void put_u16(uint8_t *b, uint16_t v) { b[0] = (uint8_t)v; b[1] = (uint8_t)(v >> 8); }",
        "static void put_u32(uint8_t *b, uint32_t v)",
        "{",
        "    b[0] = (uint8_t)v; b[1] = (uint8_t)(v >> 8); b[2] = (uint8_t)(v >> 16); b[3] = (uint8_t)(v >> 24);",
        "}",
        "static uint8_t get_u8(const uint8_t *b) { return b[0]; }",
        "static uint16_t get_u16(const uint8_t *b) { return (uint16_t)(b[0] | ((uint16_t)b[1] << 8)); }",
        "static uint32_t get_u32(const uint8_t *b)",
        "{",
        "    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);",
        "}",
        "#endif",
        "",
    ]
    used = {f.type for m in schema.messages for f in m.fields}
    # Keep helpers no message uses out of the file (unused statics are warnings).
    for bits in ("8", "16", "32"):
        if not any(t.endswith(bits) for t in used):
            out = [line for line in out if f"_u{bits}(" not in line]
    for m in schema.messages:
        n = m.lower
        out.append(f"uint8_t cnp_{n}_pack(const cnp_{n}_t *m, uint8_t *buf)")
        out.append("{")
        if not m.fields:
            out.append("    (void)m;")
            out.append("    (void)buf;")
        else:
            out.append("#if CNP_WIRE_IS_STRUCT")
            out.append(f"    memcpy(buf, m, CNP_{m.name}_LEN);")
            out.append("#else")
            off = 0
            for f in m.fields:
                bits = f.size * 8
                cast = f"(uint{bits}_t)" if f.type.startswith("i") else ""
                out.append(f"    put_u{bits}(buf + {off}, {cast}m->{f.name});")
                off += f.size
            out.append("#endif")
        out.append(f"    return CNP_{m.name}_LEN;")
        out.append("}")
        out.append("")
        out.append(f"bool cnp_{n}_unpack(const uint8_t *p, uint8_t len, cnp_{n}_t *m)")
        out.append("{")
        out.append(f"    if (len != CNP_{m.name}_LEN)")
        out.append("        return false;")
        if not m.fields:
            out.append("    (void)p;")
            out.append("    m->none = 0;")
        else:
            out.append("#if CNP_WIRE_IS_STRUCT")
            out.append(f"    memcpy(m, p, CNP_{m.name}_LEN);")
            out.append("#else")
            off = 0
            for f in m.fields:
                bits = f.size * 8
                cast = f"({f.ctype})" if f.type.startswith("i") else ""
                out.append(f"    m->{f.name} = {cast}get_u{bits}(p + {off});")
                off += f.size
            out.append("#endif")
        out.append("    return true;")
        out.append("}")
        out.append("")
        out.append(f"bool cnp_{n}_valid(const cnp_{n}_t *m)")
        out.append("{")
        conds = [c for c in (c_valid_expr(f, schema) for f in m.fields) if c]
        if conds:
            out.append("    return " + "\n        && ".join(conds) + ";")
        else:
            out.append("    (void)m;")
            out.append("    return true;")
        out.append("}")
        out.append("")
    out.append("int8_t cnp_msg_len(uint8_t msg_id)")
    out.append("{")
    out.append("    switch (msg_id) {")
    for m in schema.messages:
        out.append(f"    case CNP_MSG_{m.name}: return CNP_{m.name}_LEN;")
    out.append("    default: return -1;")
    out.append("    }")
    out.append("}")
    out.append("")
    return "\n".join(out)


# ---- Python ------------------------------------------------------------------------------


def py_const(name: str) -> str:
    return "".join(p.capitalize() for p in name.split("_"))


def gen_python(schema: Schema) -> str:
    out = [
        '"""curlnav protocol messages: one frozen dataclass per message, with its id and wire layout.',
        "",
        "Generated by tools/protogen.py from protocol/messages.toml: edit the TOML, not this file.",
        '"""',
        "",
        "from __future__ import annotations",
        "",
        "import enum",
        "import struct",
        "from dataclasses import dataclass",
        "from typing import ClassVar",
        "",
        f"PROTOCOL_VERSION = {schema.version}",
        f"MAX_PAYLOAD = {schema.max_payload}",
        f"HEADER_LEN = {schema.header_len}",
        f"CRC_LEN = {schema.crc_len}",
        "",
        "",
        "@dataclass(frozen=True)",
        "class FieldSpec:",
        '    """One payload field: wire type, valid range and meaning."""',
        "",
        "    name: str",
        "    type: str",
        "    lo: int",
        "    hi: int",
        "    also: int | None = None",
        '    scale: str = ""',
        '    units: str = ""',
        '    enum: str = ""',
        '    flags: str = ""',
        '    doc: str = ""',
        "",
        "    def valid(self, value: int) -> bool:",
        "        if self.enum:",
        "            return value in ENUMS[self.enum]._value2member_map_",
        "        return self.lo <= value <= self.hi or value == self.also",
        "",
        "",
        "class Message:",
        '    """Base of every message class; MSG_ID, NAME, FORMAT and FIELDS describe the wire layout."""',
        "",
        "    MSG_ID: ClassVar[int]",
        "    NAME: ClassVar[str]",
        "    FORMAT: ClassVar[str]",
        "    FIELDS: ClassVar[tuple[FieldSpec, ...]]",
        "    LENGTH: ClassVar[int]",
        "",
        "",
    ]
    for name, table in schema.enums.items():
        out.append(f"class {py_const(name)}(enum.IntEnum):")
        out.append(f'    """{table.get("doc", name)}"""')
        out.append("")
        for vname, value in table["values"].items():
            out.append(f"    {vname.upper()} = {value}")
        out.append("")
        out.append("")
    for name, table in schema.flags.items():
        out.append(f"class {py_const(name)}Flag(enum.IntFlag):")
        out.append(f'    """{table.get("doc", name)}"""')
        out.append("")
        for bname, bit in table["bits"].items():
            out.append(f"    {bname.upper()} = 1 << {bit}")
        out.append("")
        out.append("")
    out.append("ENUMS: dict[str, type[enum.IntEnum]] = {")
    for name in schema.enums:
        out.append(f'    "{name}": {py_const(name)},')
    out.append("}")
    out.append("FLAGS: dict[str, type[enum.IntFlag]] = {")
    for name in schema.flags:
        out.append(f'    "{name}": {py_const(name)}Flag,')
    out.append("}")
    out.append("")
    out.append("")
    for m in schema.messages:
        out.append("@dataclass(frozen=True)")
        out.append(f"class {m.pyclass}(Message):")
        out.append(f'    """{m.name} (0x{m.id:02X}, {m.direction.replace("_", " ")}): {m.doc}"""')
        out.append("")
        out.append(f"    MSG_ID: ClassVar[int] = 0x{m.id:02X}")
        out.append(f'    NAME: ClassVar[str] = "{m.name}"')
        out.append(f'    DIRECTION: ClassVar[str] = "{m.direction}"')
        out.append(f'    FORMAT: ClassVar[str] = "{m.fmt}"')
        out.append(f"    LENGTH: ClassVar[int] = {m.length}")
        if m.fields:
            out.append("    FIELDS: ClassVar[tuple[FieldSpec, ...]] = (")
            for f in m.fields:
                args = [repr(f.name), repr(f.type), str(f.lo), str(f.hi)]
                for key in ("also", "scale", "units", "enum", "flags", "doc"):
                    val = getattr(f, key)
                    if val not in (None, ""):
                        args.append(f"{key}={val!r}")
                out.append(f"        FieldSpec({', '.join(args)}),")
            out.append("    )")
            out.append("")
            for f in m.fields:
                out.append(f"    {f.name}: int")
        else:
            out.append("    FIELDS: ClassVar[tuple[FieldSpec, ...]] = ()")
        out.append("")
        out.append("")
    out.append("MESSAGES: tuple[type[Message], ...] = (")
    for m in schema.messages:
        out.append(f"    {m.pyclass},")
    out.append(")")
    out.append("MESSAGES_BY_ID: dict[int, type[Message]] = {cls.MSG_ID: cls for cls in MESSAGES}")
    out.append("MESSAGES_BY_NAME: dict[str, type[Message]] = {cls.NAME: cls for cls in MESSAGES}")
    out.append("")
    # Catch a generator bug here rather than on the wire.
    out.append("for _cls in MESSAGES:")
    out.append("    assert struct.calcsize(_cls.FORMAT) == _cls.LENGTH, _cls.NAME")
    out.append("")
    return "\n".join(out)


# ---- vectors -----------------------------------------------------------------------------


def load_vectors() -> tuple[list[dict], list[dict]]:
    messages = json.loads((VECTORS / "messages.json").read_text())["vectors"]
    streams = json.loads((VECTORS / "streams.json").read_text())["vectors"]
    return messages, streams


def gen_spec_examples(schema: Schema) -> str:
    """Markdown for SPEC.md: one worked example per message, taken from the vectors."""
    msg_vectors, _ = load_vectors()
    first: dict[str, dict] = {}
    for v in msg_vectors:
        first.setdefault(v["message"], v)
    lines = [EXAMPLES_BEGIN, ""]
    for m in schema.messages:
        v = first.get(m.name)
        if v is None:
            raise SchemaError(f"protocol/vectors/messages.json has no vector for {m.name}")
        fields = ", ".join(f"{k}={val}" for k, val in v["fields"].items()) or "no fields"
        lines.append(f"**{m.name}** seq={v['seq']}, {fields}")
        lines.append("")
        lines.append("```")
        lines.append(f"payload {v['payload_hex'] or '(empty)'}")
        lines.append(f"body    {v['body_hex']}")
        lines.append(f"frame   {v['frame_hex']}")
        lines.append("```")
        lines.append("")
    lines.append(EXAMPLES_END)
    return "\n".join(lines)


def field_range(f: Field, schema: Schema) -> str:
    if f.enum:
        return ", ".join(f"{v} {k}" for k, v in schema.enums[f.enum]["values"].items())
    if f.flags:
        return "bits: " + ", ".join(f"{b} {k}" for k, b in schema.flags[f.flags]["bits"].items())
    text = f"{f.lo}..{f.hi}"
    if f.also is not None:
        text = f"{f.also}, or {text}"
    return text


def gen_spec_reference(schema: Schema) -> str:
    """Markdown for SPEC.md: every message's id, length and fields, from messages.toml."""
    lines = [REFERENCE_BEGIN, ""]
    lines.append("| id | message | direction | payload bytes |")
    lines.append("|---|---|---|---|")
    for m in schema.messages:
        arrow = "host -> firmware" if m.direction == "host_to_fw" else "firmware -> host"
        lines.append(f"| 0x{m.id:02X} | {m.name} | {arrow} | {m.length} |")
    lines.append("")
    for m in schema.messages:
        lines.append(f"#### {m.name} (0x{m.id:02X}, {m.length}-byte payload)")
        lines.append("")
        lines.append(m.doc)
        lines.append("")
        if not m.fields:
            lines.append("No payload.")
            lines.append("")
            continue
        lines.append("| offset | field | type | valid values | scale, units | meaning |")
        lines.append("|---|---|---|---|---|---|")
        off = 0
        for f in m.fields:
            units = ", ".join(x for x in (f.scale, f.units) if x)
            lines.append(f"| {off} | `{f.name}` | {f.type} | {field_range(f, schema)} | {units} | {f.doc} |")
            off += f.size
        lines.append("")
    lines.append(REFERENCE_END)
    return "\n".join(lines)


def replace_block(text: str, begin: str, end: str, block: str) -> str:
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < 0:
        raise SchemaError(f"{SPEC} lacks the markers {begin!r} ... {end!r}")
    return text[:start] + block + text[stop + len(end) :]


def update_spec(text: str, schema: Schema) -> str:
    text = replace_block(text, REFERENCE_BEGIN, REFERENCE_END, gen_spec_reference(schema))
    return replace_block(text, EXAMPLES_BEGIN, EXAMPLES_END, gen_spec_examples(schema))


def c_int(value: int, ftype: str) -> str:
    """A C literal for value that needs no implicit widening (INT32_MIN has no literal)."""
    if value == -(2**31):
        return "(-2147483647 - 1)"
    return f"{value}u" if ftype.startswith("u") else str(value)


def c_bytes(hexstr: str) -> str:
    data = bytes.fromhex(hexstr)
    return "{" + ", ".join(f"0x{b:02X}" for b in data) + "}" if data else "{0}"


def gen_c_vectors(schema: Schema) -> str:
    """The vector JSON files as C data for tests/protocol/c (test code only)."""
    msg_vectors, streams = load_vectors()
    by_name = {m.name: m for m in schema.messages}
    out = [
        "/* Shared protocol vectors as C data: generated by tools/protogen.py --c-vectors",
        " * from protocol/vectors/messages.json and streams.json at build time. */",
        '#include "cnp_messages.h"',
        "#include <stddef.h>",
        "",
    ]
    # One check function per vector: pack the expected struct, compare fields of an unpacked one.
    for i, v in enumerate(msg_vectors):
        m = by_name[v["message"]]
        n = m.lower
        ftypes = {f.name: f.type for f in m.fields}
        init = ", ".join(f".{k} = {c_int(val, ftypes[k])}" for k, val in v["fields"].items()) or ".none = 0"
        out.append(f"static const uint8_t mv{i}_payload[] = {c_bytes(v['payload_hex'])};")
        out.append(f"static const uint8_t mv{i}_frame[] = {c_bytes(v['frame_hex'])};")
        out.append(f"static uint8_t mv{i}_pack(uint8_t *buf)")
        out.append(f"{{ const cnp_{n}_t m = {{{init}}}; return cnp_{n}_pack(&m, buf); }}")
        out.append(f"static bool mv{i}_unpack_matches(const uint8_t *p, uint8_t len)")
        out.append(f"{{ cnp_{n}_t m; if (!cnp_{n}_unpack(p, len, &m)) return false;")
        conds = [f"m.{k} == ({TYPES[ftypes[k]][0]}){c_int(val, ftypes[k])}" for k, val in v["fields"].items()]
        out.append("  return " + (" && ".join(conds) if conds else "true") + "; }")
        out.append(f"static bool mv{i}_valid(void)")
        out.append(f"{{ const cnp_{n}_t m = {{{init}}}; return cnp_{n}_valid(&m); }}")
    out.append("")
    out.append("typedef struct {")
    out.append("    const char *name; uint8_t msg_id; uint16_t seq;")
    out.append("    const uint8_t *payload; size_t payload_len; const uint8_t *frame; size_t frame_len;")
    out.append("    bool valid; uint8_t (*pack)(uint8_t *buf);")
    out.append("    bool (*unpack_matches)(const uint8_t *p, uint8_t len); bool (*check_valid)(void);")
    out.append("} msg_vector_t;")
    out.append("")
    out.append("static const msg_vector_t MSG_VECTORS[] = {")
    for i, v in enumerate(msg_vectors):
        m = by_name[v["message"]]
        plen = len(bytes.fromhex(v["payload_hex"]))
        flen = len(bytes.fromhex(v["frame_hex"]))
        out.append(
            f'    {{"{v["name"]}", 0x{m.id:02X}, {v["seq"]}, mv{i}_payload, {plen}, mv{i}_frame, {flen}, '
            f"{str(v['valid']).lower()}, mv{i}_pack, mv{i}_unpack_matches, mv{i}_valid}},"
        )
    out.append("};")
    out.append(f"#define MSG_VECTOR_COUNT {len(msg_vectors)}")
    out.append("")
    out.append("typedef struct { const char *kind; int msg_id; int seq; } stream_event_t;")
    out.append("typedef struct {")
    out.append("    const char *name; const uint8_t *stream; size_t stream_len;")
    out.append("    const stream_event_t *events; size_t event_count;")
    out.append("} stream_vector_t;")
    out.append("")
    for i, v in enumerate(streams):
        out.append(f"static const uint8_t sv{i}_stream[] = {c_bytes(v['stream_hex'])};")
        evs = []
        for e in v["events"]:
            evs.append(f'{{"{e["kind"]}", {e.get("msg_id", -1)}, {e.get("seq", -1)}}}')
        out.append(f"static const stream_event_t sv{i}_events[] = {{{', '.join(evs) or '{0}'}}};")
    out.append("static const stream_vector_t STREAM_VECTORS[] = {")
    for i, v in enumerate(streams):
        slen = len(bytes.fromhex(v["stream_hex"]))
        out.append(f'    {{"{v["name"]}", sv{i}_stream, {slen}, sv{i}_events, {len(v["events"])}}},')
    out.append("};")
    out.append(f"#define STREAM_VECTOR_COUNT {len(streams)}")
    out.append("")
    out.append("/* Unpack and range-check any message by id: false for unknown ids and bad lengths. */")
    out.append("static bool vec_unpack_any(uint8_t msg_id, const uint8_t *p, uint8_t len, bool *valid)")
    out.append("{")
    out.append("    switch (msg_id) {")
    for m in schema.messages:
        out.append(
            f"    case CNP_MSG_{m.name}: {{ cnp_{m.lower}_t m; if (!cnp_{m.lower}_unpack(p, len, &m)) return false;"
            f" *valid = cnp_{m.lower}_valid(&m); return true; }}"
        )
    out.append("    default: return false;")
    out.append("    }")
    out.append("}")
    crc = json.loads((VECTORS / "messages.json").read_text())["crc16"]
    out.append(f'#define CRC_CHECK_INPUT "{crc["check_input"]}"')
    out.append(f"#define CRC_CHECK_VALUE 0x{crc['check']:04X}u")
    out.append("")
    return "\n".join(out)


# ---- main --------------------------------------------------------------------------------


def outputs(schema: Schema) -> dict[Path, str]:
    files = {
        C_HEADER: gen_c_header(schema),
        C_SOURCE: gen_c_source(schema),
        PY_MODULE: gen_python(schema),
    }
    if SPEC.exists() and (VECTORS / "messages.json").exists():
        files[SPEC] = update_spec(SPEC.read_text(), schema)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail if a generated file is stale")
    ap.add_argument("--c-vectors", metavar="OUT", help="write the vectors as a C include to OUT")
    args = ap.parse_args(argv)
    try:
        schema = load_schema()
        if args.c_vectors:
            Path(args.c_vectors).parent.mkdir(parents=True, exist_ok=True)
            Path(args.c_vectors).write_text(gen_c_vectors(schema))
            return 0
        stale = []
        for path, text in outputs(schema).items():
            current = path.read_text() if path.exists() else None
            if current == text:
                continue
            stale.append(path.relative_to(ROOT))
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
    except (SchemaError, KeyError, json.JSONDecodeError) as exc:
        print(f"protogen: {exc}", file=sys.stderr)
        return 1
    if args.check and stale:
        print("protogen: stale generated files (run `make proto-gen`): " + ", ".join(map(str, stale)), file=sys.stderr)
        return 1
    for path in stale:
        print(f"protogen: wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
