"""A SIGKILLed recorder: the flight goes on, the launcher recovers the bag, it scores.

Flush policy (bag.BagWriter, recorder_node.FLUSH_INTERVAL_NS): a chunk is closed and flushed
when it exceeds 768 KiB or when a message's log time is 0.1 s past the previous flush, so a
recorder killed when the plant is at sim time t (the recorder at most 0.5 s behind at the
defaults) leaves every message stamped up to t - 1 s.
"""
from __future__ import annotations

import json

import pytest

from graphutil import leftover_pids, read_bag_rosbags, signal_mid_flight

from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph


def test_sigkilled_recorder_leaves_a_recovered_bag_scoring_up_to_t_minus_1s(tmp_path):
    out = tmp_path / 'run'
    proc, err, _, t_kill = signal_mid_flight(out, 'recorder', 6.0, '--duration', '15',
                                             '--observers', 'smo', '--feedback', 'smo')
    assert t_kill >= 6.0
    assert proc.returncode == 4, err[-3000:]           # aborted: the record is incomplete
    assert (out / 'flight.raw').is_dir(), 'the raw file is kept'
    score = json.loads((out / 'score.json').read_text())
    truth = score['mse']['smo']
    assert truth['t_start'] == 0.0
    assert truth['t_end'] >= t_kill - 1.0, (truth['t_end'], t_kill)
    msgs, _ = read_bag_rosbags(out / 'flight')        # a finished bag the independent reader opens
    assert len(msgs[T.TRUTH]) >= int((t_kill - 1.0) * 200)
    assert score['steps'] < 15 * 200            # the bag ends where the recorder died
    assert score['outcome'] == 'aborted'         # ... and says so
    assert leftover_pids(out) == []
