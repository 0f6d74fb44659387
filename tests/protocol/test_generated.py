"""Generated files are fresh (C and Python messages, vectors, SPEC.md), and SPEC.md's examples are
what the encoder produces."""

from __future__ import annotations

import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from curlnav.protocol import MESSAGES_BY_NAME, encode

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
import protogen  # noqa: E402


def test_generated_code_is_fresh():
    proc = subprocess.run([sys.executable, "tools/protogen.py", "--check"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_vectors_are_fresh():
    proc = subprocess.run(
        [sys.executable, "protocol/vectors/make_vectors.py", "--check"], cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr


def test_a_schema_change_makes_the_committed_files_stale():
    schema = protogen.load_schema()
    drive = next(m for m in schema.messages if m.name == "DRIVE")
    drive.fields[2] = replace(drive.fields[2], name="ttl")
    for path, text in protogen.outputs(schema).items():
        if path.suffix in (".h", ".c", ".py"):
            assert path.read_text() != text, f"{path} would not change"


def test_schema_errors_are_refused(tmp_path):
    bad = tmp_path / "messages.toml"
    text = (ROOT / "protocol" / "messages.toml").read_text()
    bad.write_text(text.replace("id = 0x03", "id = 0x02"))
    with pytest.raises(protogen.SchemaError, match="already used by DRIVE"):
        protogen.load_schema(bad)
    bad.write_text(text.replace("id = 0x82", "id = 0x42"))
    with pytest.raises(protogen.SchemaError, match="firmware-to-host ids"):
        protogen.load_schema(bad)


def spec_examples():
    spec = (ROOT / "protocol" / "SPEC.md").read_text()
    pattern = re.compile(r"\*\*(\w+)\*\* seq=(\d+), (.*?)\n\n```\npayload .*\nbody    .*\nframe   ([0-9a-f]+)\n```")
    return pattern.findall(spec)


def test_spec_has_an_example_for_every_message():
    assert sorted(name for name, *_ in spec_examples()) == sorted(MESSAGES_BY_NAME)


@pytest.mark.parametrize("name,seq,fields,frame", spec_examples(), ids=lambda x: str(x)[:20])
def test_spec_example_is_what_the_encoder_writes(name, seq, fields, frame):
    values = {} if fields == "no fields" else {k: int(v) for k, v in (pair.split("=") for pair in fields.split(", "))}
    assert encode(MESSAGES_BY_NAME[name](**values), int(seq)).hex() == frame
