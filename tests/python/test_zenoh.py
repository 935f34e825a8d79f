"""The suite over Zenoh, seen by a real Zenoh client no one here wrote (issue 26, deliverable 3).

`eclipse-zenoh` (Python) is a client of `wncs-node router`; the suite of live_launch.yaml runs in
lockstep with `--middleware zenoh` (rmw_zenoh's wire protocol), its nodes peers of that router.
The client:

* subscribes to the rmw_zenoh key expressions of /fe/mcu/estimate and /diagnostics
  (`<domain>/<topic>/<type>/<type hash>`) with the types' real hashes (rosidl's, rosbags'), as an
  rmw_zenoh subscriber names them, decodes the CDR payloads with `rosbags`' types registered from
  msgs/ and checks the rmw_zenoh attachment (sequence number, source timestamp, writer id) of
  every sample;
* publishes a FaultInjection SET on /fault_injection/command under its rmw_zenoh key, with the
  real type hash, during the start delay: the injector acts on it and the supervisor scores it;
* calls the injector's ListFaults service as an rmw_zenoh client does (a query with the request
  and the attachment) and finds the fault it injected; a request that is no CDR gets no reply;
* lists the graph's nodes with a liveliness query on `@ros2_lv/<domain>/**`, and checks every
  publisher's and subscription's token: its node, its type hash, its QoS;
* lists, describes, gets and sets the supervisor's parameters through rcl_interfaces' services on
  their rmw_zenoh keys (the hashes from the ROS 2 wheel's type descriptions, the requests from its
  .srv files), as `ros2 param` over rmw_zenoh would, and gets each accepted set on
  /parameter_events;
* joins /tdma/run (TransientLocal) after the clock sent the roster, with zenoh-ext's advanced
  subscriber, and gets it from the publisher's cache.

A second run, with `RMW_IMPLEMENTATION=rmw_zenoh_cpp` as a ROS 2 user sets it, is recorded by
`wncs bag record` over Zenoh, and the nodes' /rosout records reach the client.

Run by scripts/pytest inside a private network namespace.
"""

import contextlib
import csv
import json
import os
import re
import socket
import struct
import subprocess
import time
from pathlib import Path

import numpy
import zenoh
import zenoh.ext
from rosbags.typesys import get_types_from_msg
from wncs_record import record_run
from wncs_typestore import typestore

ROOT = Path(__file__).resolve().parents[2]
NODE_EXE = ROOT / "target" / "debug" / "wncs-node"
LAUNCH = ROOT / "nodes" / "tests" / "data" / "live_launch.yaml"
#: Where rosidl's type descriptions are: wncs_msgs' own build, and the ROS 2 wheels' share/.
SHARES = {"wncs_msgs": ROOT / "target" / "ros" / "wncs_msgs" / "share" / "wncs_msgs",
          "rcl_interfaces": ROOT / "target" / "py" / "share" / "rcl_interfaces"}
ROUTER = ("127.0.0.1", 7447)
#: The rcl_interfaces parameter services the test calls (every node serves them and GetParameterTypes).
PARAMETER_SERVICES = ["ListParameters", "GetParameters", "DescribeParameters", "SetParameters",
                      "SetParametersAtomically"]


def type_hash(name, kind="msg", package="wncs_msgs"):
    """The REP-2016 hash rosidl computed for <package>/<kind>/<name>."""
    found = list((SHARES[package] / kind).rglob(f"{name}.json"))
    assert found, f"no type description of {name} under {SHARES[package] / kind}"
    doc = json.loads(found[0].read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == f"{package}/{kind}/{name}")


def register_parameter_services(store):
    """rcl_interfaces' parameter services, from the .srv files of the ROS 2 wheel, as the messages
    `rcl_interfaces/msg/<Name>_Request` and `_Response` (rosbags knows no services)."""
    types = {}
    for name in PARAMETER_SERVICES:
        request, response = (SHARES["rcl_interfaces"] / "srv" / f"{name}.srv").read_text().split("\n---\n")
        types.update(get_types_from_msg(request, f"rcl_interfaces/msg/{name}_Request"))
        types.update(get_types_from_msg(response, f"rcl_interfaces/msg/{name}_Response"))
    store.register(types)


def parameter_call(session, store, node, service, seq, gid, **fields):
    """Calls rcl_interfaces/srv/<service> of `node` as an rmw_zenoh client (`ros2 param` over
    rmw_zenoh): the decoded response."""
    base = re.sub(r"(?<!^)(?=[A-Z])", "_", service).lower()
    key = f"0/{node}/{base}/rcl_interfaces::srv::dds_::{service}_/{type_hash(service, 'srv', 'rcl_interfaces')}"
    request = store.types[f"rcl_interfaces/msg/{service}_Request"](**fields)
    replies = call(session, key, bytes(store.serialize_cdr(request, f"rcl_interfaces/msg/{service}_Request")), seq, gid)
    assert len(replies) == 1, (service, replies)
    payload, (reply_seq, _, reply_gid) = replies[0]
    assert (reply_seq, reply_gid) == (seq, gid), "the reply echoes the call's sequence number and id"
    return store.deserialize_cdr(payload, f"rcl_interfaces/msg/{service}_Response")


def double_parameter(store, name, value):
    """An rcl_interfaces/msg/Parameter of type double."""
    empty = {"byte_array_value": numpy.array([], dtype=numpy.uint8),
             "bool_array_value": numpy.array([], dtype=numpy.bool_),
             "integer_array_value": numpy.array([], dtype=numpy.int64),
             "double_array_value": numpy.array([], dtype=numpy.float64), "string_array_value": []}
    v = store.types["rcl_interfaces/msg/ParameterValue"](type=3, bool_value=False, integer_value=0,
                                                         double_value=value, string_value="", **empty)
    return store.types["rcl_interfaces/msg/Parameter"](name=name, value=v)


def check_parameters(session, store, events):
    """The supervisor's parameters over rmw_zenoh's service keys with rcl_interfaces' real hashes:
    listed, described (range, read-only), got, refused out of range with the reason, set and set
    back (atomically), each accepted set announced on /parameter_events (`events`: its payloads)."""
    gid = bytes(range(16, 32))
    seq = iter(range(1, 100))
    names = parameter_call(session, store, "supervisor", "ListParameters", next(seq), gid,
                           prefixes=[], depth=0).result.names
    assert {"sensor_threshold", "run_id"} <= set(names), names
    described = parameter_call(session, store, "supervisor", "DescribeParameters", next(seq), gid,
                               names=["sensor_threshold", "run_id"]).descriptors
    assert [d.name for d in described] == ["sensor_threshold", "run_id"]
    assert len(described[0].floating_point_range) == 1 and not described[0].read_only and described[1].read_only
    (value,) = parameter_call(session, store, "supervisor", "GetParameters", next(seq), gid,
                              names=["sensor_threshold"]).values
    assert value.type == 3, value
    threshold = value.double_value
    (refused,) = parameter_call(session, store, "supervisor", "SetParameters", next(seq), gid,
                                parameters=[double_parameter(store, "sensor_threshold", -1.0)]).results
    assert not refused.successful and "must be in" in refused.reason, refused
    (halved,) = parameter_call(session, store, "supervisor", "SetParameters", next(seq), gid,
                               parameters=[double_parameter(store, "sensor_threshold", threshold / 2)]).results
    assert halved.successful, halved
    (now,) = parameter_call(session, store, "supervisor", "GetParameters", next(seq), gid,
                            names=["sensor_threshold"]).values
    assert now.double_value == threshold / 2
    back = parameter_call(session, store, "supervisor", "SetParametersAtomically", next(seq), gid,
                          parameters=[double_parameter(store, "sensor_threshold", threshold)]).result
    assert back.successful, back
    end = time.monotonic() + 10
    while len(events) < 2 and time.monotonic() < end:
        time.sleep(0.05)
    announced = [store.deserialize_cdr(p, "rcl_interfaces/msg/ParameterEvent") for p in events]
    assert [(e.node, [(c.name, c.value.double_value) for c in e.changed_parameters]) for e in announced] == [
        ("/supervisor", [("sensor_threshold", threshold / 2)]), ("/supervisor", [("sensor_threshold", threshold)])]


def call(session, key, request, seq, gid):
    """A service call as an rmw_zenoh client makes it: a query on the service's key with the CDR
    request and the attachment (sequence number, time, client id). The replies' payloads and
    attachments."""
    note = struct.pack("<qqB", seq, time.time_ns(), 16) + gid
    replies = session.get(key, payload=request, attachment=note, timeout=10.0)
    return [(r.ok.payload.to_bytes(), attachment(r.ok.attachment)) for r in replies if r.ok is not None]


def attachment(zbytes):
    """rmw_zenoh's attachment: (sequence number, source timestamp ns, writer id)."""
    raw = zbytes.to_bytes()
    assert len(raw) == 33 and raw[16] == 16, raw
    seq, stamp = struct.unpack_from("<qq", raw)
    return seq, stamp, raw[17:]


def check_entity_tokens(store, tokens):
    """The nodes' liveliness tokens (split at `/`), as rmw_zenoh's graph reads them: every publisher
    and subscription belongs to a node token of the same session and node id, names its type's
    real REP-2011 hash (rosbags computes it), and carries the topic's QoS (rmw_zenoh's delta
    encoding: Reliable, Volatile and KeepLast are the defaults and stay empty)."""
    nodes = {(t[2], t[3]): t[8] for t in tokens if t[5] == "NN"}
    entities = [t for t in tokens if t[5] in ("MP", "MS")]
    assert len(entities) > 2 * len(nodes), entities[:3]
    qos = {}
    for t in entities:
        assert nodes.get((t[2], t[3])) == t[8], ("no node token of the entity", t)
        package, _, _, name = t[10].split("::")
        assert t[11] == store.hash_rihs01(f"{package}/msg/{name[:-1]}"), t
        qos[(t[5], t[9], t[8])] = t[12]
    # The MCU's estimates are Reliable, Volatile, deep (`wncs_nodes::qos`), its acks also TransientLocal.
    assert qos[("MP", "%fe%mcu%estimate", "mcu")].startswith("::,4096:"), qos
    assert qos[("MP", "%tdma%ack", "mcu")].startswith(":1:,4096:"), qos


def stop(*procs):
    """Kills those of `procs` (None: not started) still running."""
    for p in procs:
        if p is not None and p.poll() is None:
            p.kill()
            p.communicate()


@contextlib.contextmanager
def zenoh_client():
    """`wncs-node router` on the host's router address, and a Zenoh client session of it."""
    router = subprocess.Popen([str(NODE_EXE), "router"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        end = time.monotonic() + 20
        while True:
            assert router.poll() is None, router.communicate()[0]
            assert time.monotonic() < end, "wncs-node router did not listen"
            try:
                socket.create_connection(ROUTER, timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([f"tcp/{ROUTER[0]}:{ROUTER[1]}"]))
        with zenoh.open(conf) as session:
            yield session
    finally:
        stop(router)


def test_a_zenoh_client_reads_the_suite_injects_a_fault_and_lists_the_graph(tmp_path):
    store = typestore()
    register_parameter_services(store)
    out = tmp_path / "out"
    listing = subprocess.run([str(NODE_EXE), "launch", str(LAUNCH), "--list-nodes"], capture_output=True, text=True,
                             check=True).stdout
    nodes = [n["name"] for n in json.loads(listing)["nodes"]]
    suite = None
    try:
        with zenoh_client() as session:
            estimates, diagnostics = [], []
            # The keys name the types' real hashes, rosidl's and rosbags', as rmw_zenoh's subscribers do.
            session.declare_subscriber(f"0/fe/mcu/estimate/wncs_msgs::msg::dds_::FaultEstimate_/{type_hash('FaultEstimate')}",
                                       lambda s: estimates.append((str(s.key_expr), s.payload.to_bytes(),
                                                                   attachment(s.attachment))))
            roster_key = f"0/tdma/run/wncs_msgs::msg::dds_::RunMembers_/{type_hash('RunMembers')}"
            rosters, late_rosters = [], []
            session.declare_subscriber(roster_key, lambda s: rosters.append(s.payload.to_bytes()))
            diagnostic_hash = store.hash_rihs01("diagnostic_msgs/msg/DiagnosticArray")
            session.declare_subscriber(f"0/diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/{diagnostic_hash}",
                                       lambda s: diagnostics.append(s.payload.to_bytes()))
            events = []
            session.declare_subscriber(
                f"0/parameter_events/rcl_interfaces::msg::dds_::ParameterEvent_/"
                f"{store.hash_rihs01('rcl_interfaces/msg/ParameterEvent')}", lambda s: events.append(s.payload.to_bytes()))
            suite = subprocess.Popen([str(NODE_EXE), "launch", str(LAUNCH), "--middleware", "zenoh", "--out", str(out),
                                      "--start-delay", "8"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            # The graph, while the nodes wait out the start delay.
            listed, end = set(), time.monotonic() + 60
            while not set(nodes) <= listed and time.monotonic() < end and suite.poll() is None:
                tokens = [str(reply.ok.key_expr).split("/") for reply in session.liveliness().get("@ros2_lv/0/**")]
                listed = {t[8] for t in tokens if t[5] == "NN"}
                time.sleep(0.2)
            assert set(nodes) <= listed, (nodes, listed)
            check_entity_tokens(store, [t for t in tokens if t[8] in nodes])
            check_parameters(session, store, events)
            # TransientLocal: the clock sends the run's roster once; a subscriber that joins after
            # that gets it from the publisher's cache (zenoh-ext's history query, as rmw_zenoh's).
            end = time.monotonic() + 60
            while not rosters and time.monotonic() < end and suite.poll() is None:
                time.sleep(0.1)
            assert len(rosters) == 1, "the roster, sent once"
            late = zenoh.ext.declare_advanced_subscriber(
                session, roster_key, lambda s: late_rosters.append(s.payload.to_bytes()),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
            end = time.monotonic() + 20
            while not late_rosters and time.monotonic() < end:
                time.sleep(0.1)
            assert late_rosters == rosters, "a late joiner gets the latched roster"
            late.undeclare()
            # The injection, under the command topic's rmw_zenoh key.
            cmd = store.types["wncs_msgs/msg/FaultInjection"](
                header=store.types["std_msgs/msg/Header"](
                    stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="zenoh_client"),
                action=0, name="zenoh_bias", topic="/tank2/level", channel="tank2.sensor", kind="bias",
                magnitude=0.05, pattern=numpy.array([], dtype=numpy.uint8), start_slot=20000, end_slot=140000, slot=0)
            key = f"0/fault_injection/command/wncs_msgs::msg::dds_::FaultInjection_/{type_hash('FaultInjection')}"
            gid = bytes(range(16))
            note = struct.pack("<qqB", 1, time.time_ns(), 16) + gid
            session.put(key, bytes(store.serialize_cdr(cmd, "wncs_msgs/msg/FaultInjection")), attachment=note)
            # The injector's ListFaults service lists it, answering as rmw_zenoh's servers do.
            list_key = f"0/fault_injector/list_faults/wncs_msgs::srv::dds_::ListFaults_/{type_hash('ListFaults', 'srv')}"
            request = bytes(store.serialize_cdr(store.types["wncs_msgs/msg/ListFaults_Request"](),
                                                "wncs_msgs/msg/ListFaults_Request"))
            listed_faults, end = [], time.monotonic() + 30
            for seq in range(1, 1000):
                replies = call(session, list_key, request, seq, gid)
                assert len(replies) == 1, replies
                payload, (reply_seq, _, reply_gid) = replies[0]
                assert (reply_seq, reply_gid) == (seq, gid), "the reply echoes the call's sequence number and id"
                answer = store.deserialize_cdr(payload, "wncs_msgs/msg/ListFaults_Response")
                listed_faults = [f.name for f in answer.faults]
                if "zenoh_bias" in listed_faults or time.monotonic() > end:
                    break
                time.sleep(0.2)
            assert "zenoh_bias" in listed_faults and len(answer.active) == len(listed_faults), listed_faults
            assert call(session, list_key, b"not CDR", seq + 1, gid) == [], "a bad request is dropped"
            log = suite.communicate(timeout=400)[0]
    finally:
        stop(suite)
    assert suite.returncode == 0, log[-4000:]
    assert "over zenoh" in log, log[-2000:]
    assert "parameter sensor_threshold = " in log, log[-4000:]

    # Every estimate of the MCU, decoded from rmw_zenoh samples, with its attachment.
    decoded = [store.deserialize_cdr(payload, "wncs_msgs/msg/FaultEstimate") for _, payload, _ in estimates]
    summary = json.loads((out / "summary.json").read_text())
    assert len(decoded) > 6000 and [m.slot for m in decoded] == sorted(m.slot for m in decoded)
    seqs = [a[0] for _, _, a in estimates]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "sequence numbers of one writer, none lost"
    assert len({a[2] for _, _, a in estimates}) == 1 and estimates[0][2][2] != bytes(16)
    # The bias the client injected is in the estimates and scored by the supervisor.
    (score,) = summary["injections"]
    assert score["name"] == "zenoh_bias" and abs(score["estimated_amplitude"] - 0.05) < 0.05 * 0.05, score
    channel = list(decoded[0].channels).index("tank2.sensor")
    late = [m.estimate[channel] for m in decoded if 100000 <= m.slot < 140000]
    assert late and abs(sum(late) / len(late) - 0.05) < 0.005, late[:5]
    # The supervisor's records on /diagnostics.
    arrays = [store.deserialize_cdr(p, "diagnostic_msgs/msg/DiagnosticArray") for p in diagnostics]
    names = {s.name for a in arrays for s in a.status}
    assert any(n.startswith("wncs: fault estimator") for n in names), names


def test_a_run_over_zenoh_is_recorded_and_logs_to_rosout(tmp_path):
    """`RMW_IMPLEMENTATION=rmw_zenoh_cpp`, as a ROS 2 user sets it: `wncs bag record` over Zenoh
    records every estimate of a lockstep run (those of the supervisor's trace, in slot order), and
    the nodes' /rosout records reach the Zenoh client."""
    from rosbags.highlevel import AnyReader

    store = typestore()
    env = {**os.environ, "RMW_IMPLEMENTATION": "rmw_zenoh_cpp", "ROS_DISTRO": "kilted"}
    noisy = ROOT / "nodes" / "tests" / "data" / "noisy_short_launch.yaml"
    bag, out = tmp_path / "run", tmp_path / "out"
    with zenoh_client() as session:
        logs = []
        session.declare_subscriber("0/rosout/rcl_interfaces::msg::dds_::Log_/*",
                                   lambda s: logs.append(s.payload.to_bytes()))
        stderr = record_run(noisy, bag, out, env)
        assert "over zenoh" in stderr, stderr[-2000:]
    with AnyReader([bag], default_typestore=store) as reader:
        estimates = {}
        for conn, _, raw in reader.messages():
            if conn.topic == "/fe/mcu/estimate":
                msg = reader.deserialize(raw, conn.msgtype)
                estimates[msg.slot] = list(msg.estimate)
    with (out / "trace.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(estimates) == len(rows) == 1200
    channels = [k[len("fhat_"):] for k in rows[0] if k.startswith("fhat_")]
    for row, slot in zip(rows, sorted(estimates)):
        assert [float(row[f"fhat_{c}"]) for c in channels] == estimates[slot]
    records = [store.deserialize_cdr(p, "rcl_interfaces/msg/Log") for p in logs]
    assert {"clock", "supervisor", "recorder"} <= {r.name for r in records}, {r.name for r in records}
