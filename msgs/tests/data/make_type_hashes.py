#!/usr/bin/env python3
"""Regenerate type_hashes.json: the REP 2011 type hashes (RIHS01) rosidl computed for every type
wncs_msgs generates ("pkg/msg/Type" -> "RIHS01_...", and for each service "pkg/srv/Type" and its
_Request, _Response and _Event), the fixture of msgs/tests/type_hashes.rs.

The hashes are read from the JSON rosidl_generator_type_description writes (its "type_hashes"):
wncs_msgs' own from the rosidl build of msgs/ (scripts/setup-python: target/ros/wncs_msgs), the
standard interfaces' from the share/ directories of the ROS 2 Kilted wheels in the venv target/py.
Standard library only. Usage (from anywhere): python3 msgs/tests/data/make_type_hashes.py [--check]
--check: exit 1 if the committed fixture differs from the rosidl output, write nothing.
"""

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
MSGS = HERE.parents[1]  # msgs/
ROOT = MSGS.parent
FIXTURE = HERE / "type_hashes.json"


SERVICE_PARTS = ("", "_Request", "_Response", "_Event")


def generated_types():
    """pkg/msg/Type of every .msg file the crate generates a type from (as build.rs finds them:
    msg/ and srv/ of the crate and of each ros_interfaces/<package>), and per .srv file
    pkg/srv/Type with its _Request, _Response and _Event."""
    dirs = {"wncs_msgs": MSGS}
    dirs.update({p.name: p for p in (MSGS / "ros_interfaces").iterdir() if p.is_dir()})
    msgs = [f"{pkg}/msg/{f.stem}" for pkg, d in dirs.items() for f in (d / "msg").glob("*.msg")]
    srvs = [f"{pkg}/srv/{f.stem}{part}" for pkg, d in dirs.items() for f in (d / "srv").glob("*.srv")
            for part in SERVICE_PARTS]
    return sorted(msgs + srvs)


def share_dirs():
    """The share/ directories to look in: the wncs_msgs install first, then the venv's wheels."""
    return [ROOT / "target" / "ros" / "wncs_msgs" / "share", ROOT / "target" / "py" / "share"]


def rosidl_hashes(types, shares=None):
    """{pkg/msg/Type: hash} from rosidl's <share>/<pkg>/msg/<Type>.json, for each of types (a
    service's types from <share>/<pkg>/srv/<Service>.json)."""
    out, shares = {}, shares or share_dirs()
    for name in types:
        pkg, kind, typ = name.split("/")
        if kind == "srv":
            typ = next((typ[: -len(p)] for p in SERVICE_PARTS[1:] if typ.endswith(p)), typ)
        for share in shares:
            path = share / pkg / kind / f"{typ}.json"
            if path.exists():
                break
        else:
            raise SystemExit(f"no rosidl type description {pkg}/{kind}/{typ}.json in"
                             f" {[str(s) for s in shares]} (run scripts/setup-python)")
        described = json.loads(path.read_text())["type_hashes"]
        out[name] = {h["type_name"]: h["hash_string"] for h in described}[name]
    return out


def render(hashes):
    return json.dumps(dict(sorted(hashes.items())), indent=2) + "\n"


def main():
    text = render(rosidl_hashes(generated_types()))
    if "--check" in sys.argv[1:]:
        if not FIXTURE.exists() or FIXTURE.read_text() != text:
            print(f"{FIXTURE} differs from the rosidl output; regenerate it", file=sys.stderr)
            return 1
        return 0
    FIXTURE.write_text(text)
    print(f"wrote {FIXTURE} ({text.count('RIHS01_')} types)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
