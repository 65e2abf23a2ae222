"""rosbag2-compatible MCAP bags without rosbag2: writing, crash recovery, reading
(docs/protocol.md "The bag").

A bag is what rosbag2 (Jazzy, MCAP storage) leaves::

    <bag_dir>/metadata.yaml            rosbag2_bagfile_information, version 9
    <bag_dir>/<basename>_0.mcap        profile ros2, ros2msg schemas with every dependency,
                                       cdr channels, chunked, uncompressed, chunk CRCs

ROS-free: no rclpy node, no DDS. The modules:

- ``definitions``: BagError; message definitions and type hashes from the installed share
  directories; QoS profiles as YAML;
- ``writer``: BagWriter, which flushes a chunk at least every ``flush_interval_ns`` of log
  time, so a killed writer loses less than that;
- ``reader``: BagReader and open_bag, for finished, footer-less or torn files;
- ``recovery``: recover, which turns a killed writer's footer-less file into a finished bag.

Conventions taken from rosbag2 Jazzy (rosbag2_cpp LocalMessageDefinitionSource,
rosbag2_storage_mcap, rosbag2_storage yaml.hpp/qos.cpp):

- schema name ``pkg/msg/Type``, encoding ``ros2msg``, data = the type's .msg text, then for
  every transitive dependency, once, depth first in sorted order:
  ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n" + text``;
- channel metadata ``offered_qos_profiles`` (YAML text) and ``topic_type_hash`` (RIHS01);
- a metadata record ``rosbag2`` holding ``serialized_metadata`` (the metadata.yaml content,
  written at close, as rosbag2's ``update_metadata`` does);
- metadata.yaml version 9: ``offered_qos_profiles`` is a YAML sequence with string enums
  (``keep_last``, ``reliable``, ...), durations as ``{sec, nsec}``.

Deviations from rosbag2's defaults: chunk CRCs are written (rosbag2 sets noChunkCRC), and
each message gets a per-channel sequence number (1, 2, ...; rosbag2 writes 0).
"""

from .definitions import BagError, message_definition, qos_yaml, type_hash
from .reader import MAGIC, BagReader, open_bag
from .recovery import recover
from .writer import BagWriter

__all__ = [
    'MAGIC', 'BagError', 'BagReader', 'BagWriter', 'message_definition', 'open_bag',
    'qos_yaml', 'recover', 'type_hash',
]
