"""The rosidl build of msgs/ (package wncs_msgs) against the .msg sources, and a CDR fixture.

Run with scripts/pytest (it builds target/py and target/ros/wncs_msgs and sources scripts/ros-env).
The fixture data/fault_estimate.cdr (+ .json with the values) is the reference encoding for the
Rust side; regenerate it with WNCS_UPDATE_FIXTURES=1 scripts/pytest.
"""

import importlib
import json
import os
import re
import struct
from pathlib import Path

import pytest

# Nothing here talks DDS, but any rclpy.init() in this process must stay on this host.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
MSG_DIR = ROOT / "msgs" / "msg"
DATA = Path(__file__).resolve().parent / "data"
MSG_FILES = sorted(MSG_DIR.glob("*.msg"))

# .msg primitive types -> the names rosidl's get_fields_and_field_types() prints.
PRIMITIVES = {"bool": "boolean", "byte": "octet", "char": "uint8", "float32": "float",
              "float64": "double", "string": "string", "wstring": "wstring",
              **{t: t for t in ("int8", "uint8", "int16", "uint16", "int32", "uint32",
                                "int64", "uint64")}}


def parse_msg(path):
    """Fields [(name, type)] and constants {name: (type, value)} of a .msg file, in order."""
    fields, constants = [], {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"(\S+)\s+(\w+)\s*=\s*(\S+)", line)
        if m:
            constants[m[2]] = (m[1], int(m[3]) if "int" in m[1] else m[3])
            continue
        typ, name = line.split()[:2]  # a default value may follow
        fields.append((name, typ))
    return fields, constants


def rosidl_type(typ):
    """A .msg field type as rosidl prints it: float64[] -> sequence<double>, etc."""
    m = re.fullmatch(r"([\w/]+)(<=\d+)?(?:\[(<=)?(\d*)\])?", typ)
    base, str_bound, seq_bound, size = m[1], m[2], m[3], m[4]
    out = PRIMITIVES.get(base, base)
    if str_bound:
        out += "<" + str_bound[2:] + ">"
    if "[" not in typ:
        return out
    if size and not seq_bound:
        return f"{out}[{size}]"
    return f"sequence<{out}, {size}>" if size else f"sequence<{out}>"


def msg_class(path):
    return getattr(importlib.import_module("wncs_msgs.msg"), path.stem)


def test_every_msg_file_is_built():
    listed = re.findall(r'"msg/(\w+)\.msg"', (ROOT / "msgs" / "CMakeLists.txt").read_text())
    assert sorted(listed) == [p.stem for p in MSG_FILES] and len(MSG_FILES) == 9


@pytest.mark.parametrize("path", MSG_FILES, ids=lambda p: p.stem)
def test_fields_match_msg_file(path):
    fields, _ = parse_msg(path)
    expected = [(name, rosidl_type(typ)) for name, typ in fields]
    assert list(msg_class(path).get_fields_and_field_types().items()) == expected


@pytest.mark.parametrize("path", MSG_FILES, ids=lambda p: p.stem)
def test_constants_match_msg_file(path):
    _, constants = parse_msg(path)
    cls = msg_class(path)
    for name, (_, value) in constants.items():
        assert getattr(cls, name) == value, name


def test_constants_values():
    from wncs_msgs.msg import FaultAlarm, FaultInjection
    assert (FaultAlarm.CLEARED, FaultAlarm.RAISED) == (0, 1)
    assert (FaultInjection.SET, FaultInjection.CLEAR, FaultInjection.ACTIVATED,
            FaultInjection.DEACTIVATED) == (0, 1, 2, 3)


# The sample FaultEstimate of the fixture (JSON-able: the Rust side builds the same message).
SAMPLE = {
    "header": {"stamp": {"sec": 7, "nanosec": 125}, "frame_id": "mcu"},
    "slot": 42,
    "source": "mcu",
    "estimator": "krein",
    "channels": ["tank1.sensor", "pump2.actuator"],
    "estimate": [0.01, -0.5],
    "fresh": [True, False],
    "gamma": 1.5,
    "conditions_ok": True,
}

# Plain CDR (XCDR1, little endian): (struct format, alignment) of the primitives used here.
CDR = {"bool": ("<?", 1), "uint8": ("<B", 1), "int32": ("<i", 4), "uint32": ("<I", 4),
       "uint64": ("<Q", 8), "float64": ("<d", 8)}
HEADER = [("stamp", "builtin_interfaces/Time"), ("frame_id", "string")]
TIME = [("sec", "int32"), ("nanosec", "uint32")]


def encode_cdr(fields, values):
    """Our own CDR encoding with zero padding: (bytes with the 4-byte header, padding offsets)."""
    body, padding = bytearray(), []

    def align(n):
        while len(body) % n:  # aligned relative to the end of the encapsulation header
            padding.append(4 + len(body))
            body.append(0)

    def put(typ, value):
        if typ.endswith("[]"):
            put("uint32", len(value))
            for item in value:
                put(typ[:-2], item)
        elif typ == "string":
            put("uint32", len(value) + 1)
            body.extend(value.encode() + b"\0")
        elif typ in CDR:
            fmt, n = CDR[typ]
            align(n)
            body.extend(struct.pack(fmt, value))
        else:
            sub = {"std_msgs/Header": HEADER, "builtin_interfaces/Time": TIME}[typ]
            for name, t in sub:
                put(t, value[name])

    for name, typ in fields:
        put(typ, values[name])
    return b"\x00\x01\x00\x00" + bytes(body), padding


def test_fault_estimate_cdr_round_trip():
    from wncs_msgs.msg import FaultEstimate
    msg = FaultEstimate(**{k: v for k, v in SAMPLE.items() if k != "header"})
    msg.header.stamp.sec = SAMPLE["header"]["stamp"]["sec"]
    msg.header.stamp.nanosec = SAMPLE["header"]["stamp"]["nanosec"]
    msg.header.frame_id = SAMPLE["header"]["frame_id"]

    cdr = serialize_message(msg)
    assert deserialize_message(cdr, FaultEstimate) == msg

    fields, _ = parse_msg(MSG_DIR / "FaultEstimate.msg")
    ref, padding = encode_cdr(fields, SAMPLE)
    print(f"\nFaultEstimate CDR ({len(ref)} bytes): {ref.hex()}\npadding offsets: {padding}")
    # rclpy (Fast CDR) leaves padding bytes uninitialised: equal everywhere else.
    assert len(cdr) == len(ref)
    assert [b for i, b in enumerate(cdr) if i not in padding] == \
        [b for i, b in enumerate(ref) if i not in padding]
    assert deserialize_message(ref, FaultEstimate) == msg

    # The reference fixture for the Rust side (zero padding, as RustDDS and rosbags write it).
    record = {"type": "wncs_msgs/msg/FaultEstimate", "encapsulation": "CDR_LE",
              "values": SAMPLE, "hex": ref.hex(), "padding_offsets": padding,
              "note": "padding_offsets: file offsets (4-byte header included) of alignment padding,"
              " zero here; rclpy/Fast CDR leaves them uninitialised, so compare the rest"}
    cdr_file, json_file = DATA / "fault_estimate.cdr", DATA / "fault_estimate.json"
    if os.environ.get("WNCS_UPDATE_FIXTURES") == "1" or not cdr_file.exists():
        DATA.mkdir(exist_ok=True)
        cdr_file.write_bytes(ref)
        json_file.write_text(json.dumps(record, indent=2) + "\n")
    assert cdr_file.read_bytes() == ref
    assert json.loads(json_file.read_text()) == record


def test_fault_estimate_cdr_matches_rosbags():
    """rosbags (used for bag interop later) encodes the .msg-registered type identically."""
    import numpy as np
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_KILTED)
    text = (MSG_DIR / "FaultEstimate.msg").read_text()
    store.register(get_types_from_msg(text, "wncs_msgs/msg/FaultEstimate"))
    t = store.types
    header = t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](
        **SAMPLE["header"]["stamp"]), frame_id=SAMPLE["header"]["frame_id"])
    values = {**SAMPLE, "header": header, "estimate": np.array(SAMPLE["estimate"]),
              "fresh": np.array(SAMPLE["fresh"])}
    msg = t["wncs_msgs/msg/FaultEstimate"](**values)
    ref, _ = encode_cdr(parse_msg(MSG_DIR / "FaultEstimate.msg")[0], SAMPLE)
    assert bytes(store.serialize_cdr(msg, "wncs_msgs/msg/FaultEstimate")) == ref


def _load_script(name):
    """A fixture script of msgs/tests/data as a module."""
    import importlib.util
    path = ROOT / "msgs" / "tests" / "data" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_type_hash_fixture_matches_rosidl_build():
    """msgs/tests/data/type_hashes.json, against which the Rust RosMessage::TYPE_HASH (REP 2011)
    is tested, holds exactly the hashes rosidl_generator_type_description wrote for this build:
    wncs_msgs from target/ros/wncs_msgs, the standard types from the wheels, both found through
    the ament index (AMENT_PREFIX_PATH of scripts/ros-env). Regenerate it with
    python3 msgs/tests/data/make_type_hashes.py."""
    from ament_index_python.packages import get_package_share_directory

    make = _load_script("make_type_hashes")
    fixture = json.loads(make.FIXTURE.read_text())
    types = make.generated_types()
    assert sorted(fixture) == types and len(types) >= 14
    assert Path(get_package_share_directory("wncs_msgs")).resolve() == \
        (ROOT / "target" / "ros" / "wncs_msgs" / "share" / "wncs_msgs").resolve()
    shares = {Path(get_package_share_directory(name.split("/")[0])).parent for name in types}
    assert make.rosidl_hashes(types, sorted(shares)) == fixture


def test_type_hash_samples_match_rosidl():
    """msgs/tests/data/sample_type_hashes.json (tests/type_hash_algorithm.rs: build.rs on every
    field type) is what the installed rosidl computes for rihs_samples/msg/*.msg now."""
    make = _load_script("make_sample_hashes")
    assert make.rosidl_hashes() == json.loads(make.FIXTURE.read_text())
