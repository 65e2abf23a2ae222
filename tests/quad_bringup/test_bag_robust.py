"""Robust scoring of bags from other tools (mcap_ros2, rosbags, plain mcap writers, foreign
types): a clear ScoreError, never a traceback. Truncated, incomplete and corrupt bags, and
files that are not bags, built from a real flight of the node graph:
tests/graph/test_bag_robust_graph.py.
"""
from __future__ import annotations

import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from quad_bringup.evaluate.flightdata import ScoreError
from quad_bringup.evaluate.score import score_bag


# ------------------------------------------------------------------ (c) other tools' bags

def test_mcap_ros2_writer_bag_with_foreign_types(tmp_path):
    from mcap_ros2.writer import Writer
    path = tmp_path / 'other.mcap'
    with open(path, 'wb') as f:
        w = Writer(f)                          # zstd chunks, mcap_ros2's defaults
        blob = w.register_msgdef('acme_msgs/msg/Blob', 'float64 x\nstring note')
        point = w.register_msgdef('geometry_msgs/msg/Point', 'float64 x\nfloat64 y\nfloat64 z')
        for k in range(50):
            w.write_message('/acme/blob', blob, {'x': k * 0.1, 'note': 'hi'}, log_time=k * 10**7)
            w.write_message('/quad/truth', point, {'x': 1.0, 'y': 2.0, 'z': 3.0},
                            log_time=k * 10**7)
        w.finish()
    with pytest.raises(ScoreError) as info:
        score_bag(path)
    msg = str(info.value)
    assert 'nothing to score: not a quadsitl flight' in msg
    assert '/acme/blob [acme_msgs/msg/Blob]' in msg
    assert '/quad/truth has type geometry_msgs/msg/Point, not nav_msgs/msg/Odometry' in msg


@pytest.mark.parametrize('plugin', ['MCAP', 'SQLITE3'])
def test_rosbags_writer_bag(tmp_path, plugin):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    String = store.types['std_msgs/msg/String']
    out = tmp_path / 'rb'
    with Writer(out, version=9, storage_plugin=getattr(StoragePlugin, plugin)) as w:
        conn = w.add_connection('/chatter', String.__msgtype__, typestore=store)
        for k in range(20):
            w.write(conn, k * 10**7, store.serialize_cdr(String(data=f'hi {k}'),
                                                         String.__msgtype__))
    with pytest.raises(ScoreError) as info:
        score_bag(out)
    msg = str(info.value)
    if plugin == 'MCAP':
        assert 'nothing to score: not a quadsitl flight' in msg
        assert '/chatter [std_msgs/msg/String]' in msg
    else:
        assert 'only MCAP storage is supported' in msg and '.db3' in msg


def test_plain_mcap_without_ros2_profile(tmp_path):
    path = tmp_path / 'json.mcap'
    with open(path, 'wb') as f:
        w = McapWriter(f, compression=CompressionType.NONE)
        w.start(profile='', library='some tool')
        sid = w.register_schema('Pose', 'jsonschema', b'{}')
        cid = w.register_channel('/pose', 'json', sid)
        w.add_message(cid, 0, b'{"x": 1}', 0)
        w.finish()
    with pytest.raises(ScoreError, match="MCAP profile is '', not ros2"):
        score_bag(path)
