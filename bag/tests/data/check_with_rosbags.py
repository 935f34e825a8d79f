"""Check that the Python `rosbags` package reads a bag written by wncs_bag.

From the workspace root:

    cargo run -p wncs_bag --example write_bag -- target/rosbags_check
    target/py/bin/python bag/tests/data/check_with_rosbags.py target/rosbags_check

Exits 0 and prints "ok" if rosbags opens the bag (metadata.yaml v9, several .mcap files),
finds both topics with their types, QoS and counts, and deserializes every message with
the types registered from the schemas stored in the bag.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


def main(path: Path) -> None:
    typestore = get_typestore(Stores.EMPTY)
    files = sorted(path.glob('*.mcap'))
    assert len(files) > 1, f'expected a split bag, got {files}'
    with Reader(path) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == {'/chatter', '/estimate'}, conns
        assert conns['/chatter'].msgtype == 'std_msgs/msg/String'
        assert conns['/estimate'].msgtype == 'wncs_msgs/msg/Scalar'
        for c in conns.values():
            assert c.msgcount == 40, (c.topic, c.msgcount)
            qos = c.ext.offered_qos_profiles
            assert len(qos) == 1 and qos[0].depth == 10, qos
            typestore.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        chatter, estimate = [], []
        for conn, timestamp, raw in reader.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            (chatter if conn.topic == '/chatter' else estimate).append((timestamp, msg))
        assert [m.data for _, m in chatter] == [f'hello {i}' for i in range(40)]
        assert [m.value for _, m in estimate] == [i / 4 for i in range(40)]
        assert reader.message_count == 80
        assert reader.start_time == 1_700_000_000_000_000_000
    print('ok')


if __name__ == '__main__':
    main(Path(sys.argv[1]))
