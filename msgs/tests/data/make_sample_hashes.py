#!/usr/bin/env python3
"""Regenerate sample_type_hashes.json: the REP 2011 type hashes the real rosidl generator
(rosidl_adapter + rosidl_generator_type_description, the pip-installed ROS 2 Kilted ones) computes
for the sample package rihs_samples/msg/*.msg, which uses every field type FieldType.msg
distinguishes (msgs/tests/type_hash_algorithm.rs checks build.rs against it).

Needs the venv of scripts/setup-python: target/py/bin/python msgs/tests/data/make_sample_hashes.py
"""

import json
import sys
import tempfile
from pathlib import Path

from rosidl_adapter.msg import convert_msg_to_idl
from rosidl_generator_type_description import generate_type_hash

HERE = Path(__file__).resolve().parent
PACKAGE = "rihs_samples"
FIXTURE = HERE / "sample_type_hashes.json"


def rosidl_hashes(package_dir=HERE / PACKAGE):
    """{pkg/msg/Type: hash} of every .msg of package_dir, as rosidl's CMake build makes them."""
    with tempfile.TemporaryDirectory() as tmp:
        idl_dir, out_dir = Path(tmp) / "idl", Path(tmp) / "type_description"
        tuples = []
        for msg in sorted((package_dir / "msg").glob("*.msg")):
            convert_msg_to_idl(package_dir, PACKAGE, msg.relative_to(package_dir), idl_dir / "msg")
            tuples.append(f"{idl_dir}:msg/{msg.stem}.idl")
        args = Path(tmp) / "args.json"
        args.write_text(json.dumps({"package_name": PACKAGE, "output_dir": str(out_dir),
                                    "idl_tuples": tuples, "include_paths": []}))
        hashes = {}
        for path in generate_type_hash(str(args)):
            top = json.loads(path.read_text())["type_hashes"][0]
            hashes[top["type_name"]] = top["hash_string"]
    return dict(sorted(hashes.items()))


def main():
    text = json.dumps(rosidl_hashes(), indent=2) + "\n"
    FIXTURE.write_text(text)
    print(f"wrote {FIXTURE} ({text.count('RIHS01_')} types)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
