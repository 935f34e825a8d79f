"""Write the rosbags-made fixture bags that wncs_bag's tests read.

Run from the workspace root with the project venv (rosbags 0.11.9):

    target/py/bin/python bag/tests/data/make_fixtures.py

It (re)creates, next to this script:
- rosbags_mcap/     a rosbag2 v9 bag, storage mcap, zstd-compressed chunks (rosbags'
                    CompressionMode.STORAGE, what `ros2 bag record --storage-preset-profile
                    zstd_fast` also produces: chunk-level zstd);
- rosbags_sqlite3/  the same messages, storage sqlite3 (rosbags' schema version 4);
- rosbags_expected.json: topics, types, hashes and every message (topic, timestamp, hex bytes)
                    in the order written, for the Rust tests to compare against.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
START_NS = 1_700_000_000_000_000_000
INFINITE = QosTime(9223372036, 854775807)


def qos(depth: int, reliability: QosReliability) -> Qos:
    return Qos(
        QosHistory.KEEP_LAST,
        depth,
        reliability,
        QosDurability.VOLATILE,
        INFINITE,
        INFINITE,
        QosLiveliness.AUTOMATIC,
        INFINITE,
        False,
    )


def write_bag(path: Path, plugin: StoragePlugin, typestore, expected: dict) -> None:
    if path.exists():
        shutil.rmtree(path)
    writer = Writer(path, version=9, storage_plugin=plugin)
    if plugin == StoragePlugin.MCAP:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        string_conn = writer.add_connection(
            '/chatter',
            'std_msgs/msg/String',
            typestore=typestore,
            offered_qos_profiles=[qos(10, QosReliability.RELIABLE)],
        )
        point_conn = writer.add_connection(
            '/point',
            'geometry_msgs/msg/Point',
            typestore=typestore,
            offered_qos_profiles=[qos(1, QosReliability.BEST_EFFORT)],
        )
        string_cls = typestore.types['std_msgs/msg/String']
        point_cls = typestore.types['geometry_msgs/msg/Point']
        for i in range(12):
            t = START_NS + i * 10_000_000
            if i % 3 == 2:
                conn = point_conn
                data = typestore.serialize_cdr(point_cls(float(i), -float(i), 0.5 * i), point_cls.__msgtype__)
            else:
                conn = string_conn
                data = typestore.serialize_cdr(string_cls(f'hello {i}'), string_cls.__msgtype__)
            writer.write(conn, t, bytes(data))
            if plugin == StoragePlugin.MCAP:
                expected['messages'].append({'topic': conn.topic, 'timestamp': t, 'data': bytes(data).hex()})


def main() -> None:
    typestore = get_typestore(Stores.ROS2_KILTED)
    expected: dict = {'topics': [], 'messages': []}
    for topic, msgtype in (('/chatter', 'std_msgs/msg/String'), ('/point', 'geometry_msgs/msg/Point')):
        msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)
        expected['topics'].append(
            {'name': topic, 'type': msgtype, 'type_hash': typestore.hash_rihs01(msgtype), 'definition': msgdef}
        )
    write_bag(HERE / 'rosbags_mcap', StoragePlugin.MCAP, typestore, expected)
    write_bag(HERE / 'rosbags_sqlite3', StoragePlugin.SQLITE3, typestore, expected)
    (HERE / 'rosbags_expected.json').write_text(json.dumps(expected, indent=1) + '\n')


if __name__ == '__main__':
    main()
