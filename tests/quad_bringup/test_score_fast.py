"""Fast scoring (issue 12): the bulk reading of a bag (BagReader.batches + wire.decode_many)
gives exactly the data and the score of the per-message reading (every message
deserialized and converted on its own), on a clean bag and on bags with malformed
messages, duplicate or foreign stamps, a torn end or a corrupt chunk; the plots decimate by
min/max per bucket (peaks kept) and reuse the data the scorer just read."""
from __future__ import annotations

import json
import math
import os
import struct

import numpy as np
import pytest

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_bringup.evaluate import flightdata as F
from quad_bringup.evaluate import plot as P
from quad_bringup.evaluate.flightdata import FlightData
from quad_bringup.evaluate.score import score_bag, score_flight, write_run_scores
from quad_bringup.record.bag import BagWriter, open_bag, qos_yaml
from quad_bringup.record.bag import reader as R
from quad_msgs_py import topics as T

SERIES = ('truth', 'measurement', 'reference', 'control')


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('fast') / 'flight'
    fly(resolve(None, ['run.truth_oracle=true'], duration_s=2.0), path)
    return path


def _dump(score) -> str:
    return json.dumps(score, indent=1, sort_keys=True)


def assert_same_data(a: FlightData, b: FlightData):
    for name in SERIES:
        x, y = getattr(a, name), getattr(b, name)
        assert x.stamps.tobytes() == y.stamps.tobytes(), name
        assert x.array.tobytes() == y.array.tobytes(), name
    assert list(a.estimates) == list(b.estimates) or set(a.estimates) == set(b.estimates)
    for name in a.estimates:
        assert a.estimates[name].stamps.tobytes() == b.estimates[name].stamps.tobytes()
        assert a.estimates[name].array.tobytes() == b.estimates[name].array.tobytes(), name
    assert a.events == b.events and a.feedback == b.feedback
    assert a.plant_health == b.plant_health and a.run == b.run
    assert a.problems == b.problems and a.complete == b.complete
    for window in (None, (0.5, 1.5)):
        assert _dump(score_flight(a, window)) == _dump(score_flight(b, window))


def bulk_only(monkeypatch):
    """Make a fallback to the per-message reading fail the test."""
    def no(*_):
        raise AssertionError('fell back to the per-message reading')
    monkeypatch.setattr(FlightData, '_read_per_message', no)


def test_bulk_reading_equals_the_per_message_reading(bag, monkeypatch):
    slow = FlightData(bag, bulk=False)
    with monkeypatch.context() as m:
        bulk_only(m)
        fast = FlightData(bag)
    assert_same_data(fast, slow)
    assert len(fast.truth) == 400 and set(fast.estimates) >= {'mlnn', 'smo', 'ekf'}
    assert fast.problems == []
    # and as the Mapping the callers use (stamp -> a copy of the row)
    s = fast.truth.stamps[7]
    assert int(s) in fast.truth and np.array_equal(fast.truth[int(s)], fast.truth.array[7])
    assert list(fast.truth)[:2] == [int(fast.truth.stamps[0]), int(fast.truth.stamps[1])]


def test_walking_the_chunks_equals_the_message_indexes(bag, monkeypatch):
    indexed = FlightData(bag)
    monkeypatch.setattr(R._FileData, '_indexed_messages', lambda *a: False)
    bulk_only(monkeypatch)
    assert_same_data(FlightData(bag), indexed)


def _edit(payload: bytes, offset: int, fmt: str, *values) -> bytes:
    b = bytearray(payload)
    struct.pack_into(fmt, b, offset, *values)
    return bytes(b)


def _rewritten(src, dst, change):
    """A copy of the bag, each message through change(topic, i, data) -> [payloads]."""
    reader = open_bag(src)
    seen: dict[str, int] = {}
    with BagWriter(dst) as w:
        for topic, type_name in reader.topics.items():
            w.add_topic(topic, type_name, qos_yaml())
        w.add_metadata('quad_run', reader.metadata('quad_run'))
        for topic, _, log_time, data in reader.messages():
            i = seen[topic] = seen.get(topic, -1) + 1
            for k, out in enumerate(change(topic, i, data)):
                w.write(topic, out, log_time + k)
    return dst


def test_malformed_messages_duplicates_and_foreign_stamps(bag, tmp_path):
    nan = float('nan')

    def change(topic, i, data):
        if topic == T.TRUTH and i == 5:
            return [data[:100]]                               # truncated
        if topic == T.TRUTH and i == 9:                       # a later duplicate stamp
            return [data, _edit(data, 44, '<d', 123.0)]
        if topic == T.estimate_topic('smo') and i == 7:
            return [_edit(data, 44, '<d', nan)]               # non-finite position
        if topic == T.MEASUREMENT and i == 3:
            return [_edit(data, 52, '<4d', 0.0, 0.0, 0.0, 0.0)]   # zero quaternion
        if topic == T.CONTROL and i == 2:
            return [b'\x00\x00' + data[2:]]                   # big-endian encapsulation
        if topic == T.estimate_topic('ekf') and i == 11:      # off the step grid
            return [data, _edit(data, 8, '<I', 1234)]
        return [data]

    bad = _rewritten(bag, tmp_path / 'bad', change)
    fast, slow = FlightData(bad), FlightData(bad, bulk=False)
    assert_same_data(fast, slow)
    problems = ' | '.join(fast.problems)
    assert 'could not be decoded' in problems and 'stamped outside' in problems, problems
    assert fast.truth[int(fast.truth.stamps[9])][0] != 123.0     # the first one is kept


def test_torn_and_corrupt_bags(bag, tmp_path):
    data = next(bag.glob('*.mcap')).read_bytes()
    torn = tmp_path / 'torn.mcap'
    torn.write_bytes(data[:len(data) * 2 // 3])
    assert_same_data(FlightData(torn), FlightData(torn, bulk=False))
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0x40
    corrupt = tmp_path / 'corrupt.mcap'
    corrupt.write_bytes(bytes(flipped))
    fast = FlightData(corrupt)
    assert_same_data(fast, FlightData(corrupt, bulk=False))
    assert any('reading stopped' in p for p in fast.problems), fast.problems


def test_score_json_is_the_per_message_ones(bag, tmp_path):
    fast = _dump(score_bag(bag))
    assert fast == _dump(score_flight(FlightData(bag, bulk=False)))


def test_decimation_keeps_every_peak(bag):
    data = FlightData(bag)
    full = {n: P.figure_spec(f) for n, f in P.build_figures(data).items()}
    thin = {n: P.figure_spec(f) for n, f in P.build_figures(data, max_points=100).items()}
    k = P.bucket_size(400, 100)
    assert k == 8 and P.bucket_size(400, 400) == 1
    assert f'min and max of every {k} samples' in thin['states']['title']
    assert 'every sample' in full['states']['title']
    checked = 0
    for name in P.FIGURE_NAMES:
        for ax_full, ax_thin in zip(full[name]['axes'], thin[name]['axes']):
            assert set(ax_full['lines']) == set(ax_thin['lines'])
            for label, (t, y) in ax_full['lines'].items():
                tt, yy = ax_thin['lines'][label]
                assert len(tt) <= 100 and len(tt) < len(t)
                assert np.all(np.diff(tt) > 0)
                idx = np.searchsorted(t, tt)            # every point a real sample
                assert np.array_equal(t[idx], tt) and np.array_equal(y[idx], yy)
                assert yy.max() == y.max() and yy.min() == y.min()
                # and per bucket of k grid steps, its extremes
                b = np.round(t * 200).astype(int) // k
                bb = np.round(tt * 200).astype(int) // k
                for j in np.unique(b)[::7]:
                    assert yy[bb == j].max() == y[b == j].max()
                    assert yy[bb == j].min() == y[b == j].min()
                checked += 1
    assert checked > 40


def test_decimate_rule():
    y = np.array([0.0, 5.0, -1.0, 2.0, 2.0, 9.0, 3.0, -4.0, 1.0, 1.0])
    keep = P.decimate(np.arange(10), y, 5)
    assert keep.tolist() == [1, 2, 5, 7]
    assert P.decimate(np.arange(10), y, 1).tolist() == list(range(10))
    assert P.decimate(np.arange(3), np.ones(3), 4).tolist() == [0, 2]   # ties: first, last


def test_plots_after_the_score_reuse_its_data(bag, tmp_path):
    write_run_scores(tmp_path, bag)
    kept = F._LAST.get('data')
    assert kept is not None
    assert FlightData.load(bag) is kept           # the plots do not read the bag again
    assert FlightData.load(bag) is not kept       # handed out once
    write_run_scores(tmp_path, bag)
    kept = F._LAST.get('data')
    meta = bag / 'metadata.yaml'                  # the bag changed since: read again
    st = meta.stat()
    os.utime(meta, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    assert FlightData.load(bag) is not kept
    assert F._LAST == {}
    paths = P.plot_bag(bag, tmp_path / 'plots')
    assert [p.name for p in paths] == [f'{n}.png' for n in P.FIGURE_NAMES]


def test_received_serialized_messages_equal_the_bag(tmp_path):
    cfg = resolve(None, ['run.observers=[smo,ekf]', 'controller.feedback=smo'],
                  duration_s=1.0)
    received = FlightData.receiving(cfg)
    fly(json.loads(json.dumps(cfg)), tmp_path / 'flight', on_message=received.add_message)
    received.finish()
    from_bag = FlightData(tmp_path / 'flight')
    for name in SERIES:
        assert getattr(received, name).array.tobytes() == getattr(from_bag, name).array.tobytes()
    assert _dump(score_flight(received)) == _dump(score_flight(from_bag))
    assert math.isfinite(score_flight(received)['mse']['smo']['x'])
