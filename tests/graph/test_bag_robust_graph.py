"""Robust scoring: bad bags give a clear message (ScoreError, or score['problems'] when
part of the bag could be scored), never a traceback.

(a) truncated bags (the writer killed: the .mcap cut at an arbitrary byte, no summary or
footer), (b) bags missing topics, (c) a quadsitl bag with other tools' topics, (d) files that
are not bags. Built from one real 5 s flight (the session's seed-1 flight of
test_score_graph). Bags written by other tools alone (mcap_ros2, rosbags, plain mcap):
tests/quad_bringup/test_bag_robust.py.
"""
from __future__ import annotations

import json
import random
import shutil
import struct
from pathlib import Path

import pytest
from graphutil import flies_the_graph
from test_score_graph import session_flight

from quad_bringup.record.bag import MAGIC, BagWriter, open_bag, qos_yaml
from quad_bringup.evaluate.flightdata import FlightData, ScoreError
from quad_bringup.evaluate.score import score_bag, score_flight
from quad_bringup.evaluate.summary import score_bags, summarise

pytestmark = pytest.mark.graph

STATES = ('x', 'y', 'z', 'phi', 'theta', 'psi')


@pytest.fixture(scope='module')
@flies_the_graph
def flight(tmp_path_factory):
    run = session_flight(tmp_path_factory, 'A1')
    bag = run / 'flight'
    return {'run': run, 'bag': bag, 'mcap': next(bag.glob('*.mcap')),
            'score': score_bag(bag)}


def top_level_records(data: bytes) -> list[tuple[int, int, int]]:
    """(opcode, start, end) of the top-level MCAP records (framing only)."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from('<BQ', data, pos)
        end = pos + 9 + length
        if end > len(data):
            break
        out.append((op, pos, end))
        pos = end
        if op == 0x02:                     # footer
            break
    return out


def assert_score_ok(score):
    json.dumps(score, allow_nan=False)
    assert score['schema'] == 1 and score['outcome'] in ('completed', 'diverged', 'aborted')


# ------------------------------------------------------------------------ (a) truncated

def test_truncated_bags_score_their_complete_chunks(flight, tmp_path):
    data = flight['mcap'].read_bytes()
    records = top_level_records(data)
    chunks = [(s, e) for op, s, e in records if op == 0x06]
    assert len(chunks) >= 4, 'flushes at least every 1 s of sim time'
    first_chunk_end = chunks[0][1]
    full = flight['score']
    full_data = FlightData(flight['bag'])
    rng = random.Random(20240607)
    offsets = sorted({1, 8, 50, chunks[0][0] + 100, first_chunk_end - 1, first_chunk_end,
                      chunks[1][1] + 7, chunks[-1][0] + 1, chunks[-1][1] + 3, len(data) - 1}
                     | {rng.randrange(len(data)) for _ in range(6)})
    scored = 0
    for cut in offsets:
        path = tmp_path / f'cut{cut}.mcap'
        path.write_bytes(data[:cut])
        if cut < first_chunk_end:
            with pytest.raises(ScoreError) as info:
                score_bag(path)
            msg = str(info.value)
            assert str(path) in msg
            if cut >= records[0][2]:            # past the header record
                assert 'nothing to score' in msg and 'cut short' in msg, msg
            elif cut >= 8:
                assert 'no header record' in msg, msg
            else:
                assert 'torn inside the MCAP magic' in msg, msg
            continue
        score = score_bag(path)
        assert_score_ok(score)
        problems = ' | '.join(score['problems'])
        assert 'no footer' in problems, problems
        n_complete = sum(1 for s, e in chunks if e <= cut)
        if n_complete < len(chunks):
            assert 'incomplete bag: scored the' in problems and 'of the 1000 expected' in \
                problems, problems
            assert score['outcome'] == 'aborted' and 0 < score['steps'] < 1000
        else:
            assert 'all 1000 expected steps were read' in problems, problems
            assert score['steps'] == 1000
        # what was scored is exactly the full bag's score over the readable steps
        for name, row in score['mse'].items():
            ref = score_flight(full_data, (row['t_start'], row['t_end']))['mse'][name]
            assert row['n'] == ref['n']
            for state in STATES:
                assert row[state] == pytest.approx(ref[state], rel=1e-12, abs=0)
        assert set(score['mse']) == set(full['mse'])
        scored += 1
    assert scored >= 8


def test_truncated_bag_directories(flight, tmp_path):
    data = flight['mcap'].read_bytes()
    half = data[:len(data) // 2]
    raw = tmp_path / 'killed'                  # what a killed recorder leaves: no yaml
    raw.mkdir()
    (raw / 'killed_0.mcap').write_bytes(half)
    score = score_bag(raw)
    assert any('no metadata.yaml' in p for p in score['problems'])
    assert any('incomplete bag' in p for p in score['problems'])
    with_yaml = tmp_path / 'with_yaml'         # a finished bag whose .mcap was cut later
    with_yaml.mkdir()
    shutil.copy(flight['bag'] / 'metadata.yaml', with_yaml)
    (with_yaml / flight['mcap'].name).write_bytes(half)
    score2 = score_bag(with_yaml)
    assert any('differ from the data' in p for p in score2['problems'])
    assert score2['mse'] == score['mse']
    # and through score_bags, next to the intact bag
    scores, problems = score_bags([raw, flight['bag']])
    assert len(scores) == 2 and all(p['scored'] for p in problems)
    assert {p['bag'] for p in problems} == {str(raw)}
    assert summarise(scores)['outcomes']['A'] == {'completed': 1, 'diverged': 0, 'aborted': 1}


def test_corrupt_chunk_in_finished_bag(flight, tmp_path):
    data = bytearray(flight['mcap'].read_bytes())
    chunks = [(s, e) for op, s, e in top_level_records(bytes(data)) if op == 0x06]
    s, e = chunks[2]
    data[(s + e) // 2] ^= 0x40
    path = tmp_path / 'flipped.mcap'
    path.write_bytes(bytes(data))
    score = score_bag(path)
    assert_score_ok(score)
    assert any(p.startswith('reading stopped after log time') and 'crc' in p.lower()
               for p in score['problems']), score['problems']
    assert 0 < score['steps'] < 1000 and score['outcome'] == 'aborted'


def test_fuzzed_bags_never_raise_anything_but_score_error(flight, tmp_path):
    data = flight['mcap'].read_bytes()
    rng = random.Random(7)
    outcomes = {'scored': 0, 'refused': 0}
    for i in range(24):
        b = bytearray(data)
        for _ in range(rng.randint(1, 3)):
            pos = rng.choice([rng.randrange(len(b)), rng.randrange(4096),
                              len(b) - 1 - rng.randrange(min(len(b), 60000))])
            b[pos] ^= 1 << rng.randrange(8)
        if i % 2:
            b = b[:rng.randrange(len(b))]
        path = tmp_path / f'fuzz{i}.mcap'
        path.write_bytes(bytes(b))
        try:
            assert_score_ok(score_bag(path))
            outcomes['scored'] += 1
        except ScoreError as exc:
            assert str(exc)
            outcomes['refused'] += 1
    assert outcomes['scored'] > 0


# ---------------------------------------------------------------------- (b) missing topics

def rewrite(src: Path, out: Path, drop=(), keep_metadata=True, extra=None) -> Path:
    """A copy of bag `src` without the topics starting with any prefix in `drop`."""
    reader = open_bag(src)
    keep = lambda t: not any(t.startswith(d) for d in drop)  # noqa: E731
    with BagWriter(out) as w:
        for topic, type_name in reader.topics.items():
            if keep(topic):
                w.add_topic(topic, type_name, qos_yaml())
        if keep_metadata:
            w.add_metadata('quad_run', reader.metadata('quad_run'))
        if extra:
            extra(w)
        for topic, _, log_time, data in reader.messages():
            if keep(topic):
                w.write(topic, data, log_time)
    return out


def test_bag_without_truth(flight, tmp_path):
    score = score_bag(rewrite(flight['bag'], tmp_path / 'b', drop=['/quad/truth']))
    assert_score_ok(score)
    assert score['mse'] == {} and score['tracking_rmse'] == {}
    assert score['problems'] == ['no /quad/truth messages: nothing to score against, no MSE '
                                 'and no tracking RMSE']
    assert score['control'] == flight['score']['control']       # what could be scored
    assert score['steps'] == 1000 and score['outcome'] == 'completed'


def test_bag_without_estimates_or_measurement(flight, tmp_path):
    score = score_bag(rewrite(flight['bag'], tmp_path / 'a', drop=['/observers/']))
    assert list(score['mse']) == ['measurement']
    assert score['mse']['measurement'] == flight['score']['mse']['measurement']
    assert score['problems'] == ['no observer estimates (/observers/<name>/estimate): only '
                                 'the measurement row is scored']
    score = score_bag(rewrite(flight['bag'], tmp_path / 'b', drop=['/observers/ekf/']))
    assert list(score['mse']) == ['smo', 'measurement']
    assert score['problems'] == ['configured observers without estimates in the bag: ekf']
    score = score_bag(rewrite(flight['bag'], tmp_path / 'c', drop=['/quad/measurement']))
    assert list(score['mse']) == ['ekf', 'smo']
    assert score['problems'] == ['no /quad/measurement messages: no measurement row']
    score = score_bag(rewrite(flight['bag'], tmp_path / 'd',
                              drop=['/quad/control', '/quad/reference']))
    assert score['control'] == {} and score['mse'] == flight['score']['mse']
    assert score['problems'] == ['no /quad/reference messages: no tracking RMSE',
                                 'no /quad/control messages: no control effort']


def test_bag_without_run_metadata(flight, tmp_path):
    score = score_bag(rewrite(flight['bag'], tmp_path / 'b', keep_metadata=False))
    assert score['case'] is None and score['seed'] is None and score['duration_s'] is None
    assert score['problems'] == ['no quad_run metadata: case, seed and duration unknown']
    assert score['mse'] == flight['score']['mse'] and score['outcome'] == 'completed'
    assert summarise([score])['cases'] == ['?']


def test_bag_with_only_bookkeeping_topics(flight, tmp_path):
    bag = rewrite(flight['bag'], tmp_path / 'b', drop=['/quad/', '/observers/', '/clock'])
    with pytest.raises(ScoreError, match=r'nothing to score: no flight data .*topics: '
                                         r'/diagnostics \[diagnostic_msgs/msg/DiagnosticArray\]'):
        score_bag(bag)


# ------------------------------------------------------- (c) other tools' topics in our bag

def test_quadsitl_bag_with_extra_foreign_topic_still_scores(flight, tmp_path):
    def extra(w):
        w._add_channel('/acme/blob', 'acme_msgs/msg/Blob', 'ros2msg', b'float64 x', '', '')
        w.write('/acme/blob', b'\x00\x01\x00\x00' + bytes(8), 0)
    score = score_bag(rewrite(flight['bag'], tmp_path / 'b', extra=extra))
    assert score['mse'] == flight['score']['mse'] and 'problems' not in score


def test_graph_topic_with_a_foreign_type_is_skipped_with_a_reason(flight, tmp_path):
    def extra(w):
        w.add_topic('/observers/acme/estimate', 'geometry_msgs/msg/PointStamped', qos_yaml())
        w.write('/observers/acme/estimate', b'\x00\x01\x00\x00' + bytes(40), 0)
    score = score_bag(rewrite(flight['bag'], tmp_path / 'b', extra=extra))
    assert score['problems'] == ['/observers/acme/estimate has type '
                                 'geometry_msgs/msg/PointStamped, not nav_msgs/msg/Odometry: '
                                 'its messages were skipped']
    assert score['mse'] == flight['score']['mse']


def test_undecodable_messages_are_counted(flight, tmp_path):
    def extra(w):
        w.add_topic('/observers/junk/estimate', 'nav_msgs/msg/Odometry', qos_yaml())
        for k in range(3):
            w.write('/observers/junk/estimate', b'\x00\x01\x00\x00garbage', k)
    score = score_bag(rewrite(flight['bag'], tmp_path / 'b', extra=extra))
    assert len(score['problems']) == 1
    assert score['problems'][0].startswith('3 messages could not be decoded and were skipped '
                                           '(/observers/junk/estimate: 3; first: ')
    assert score['mse'] == flight['score']['mse']


# ---------------------------------------------------------------------------- (d) not bags

def test_files_that_are_not_bags(flight, tmp_path):
    rng = random.Random(3)
    cases = {}

    def make(name, content=None, kind='file'):
        p = tmp_path / name
        if kind == 'dir':
            p.mkdir()
        elif content is not None:
            p.write_bytes(content)
        cases[name] = p
        return p

    make('notes.txt', b'hello, this is text\n')
    make('empty.mcap', b'')
    make('text.mcap', b'definitely not a bag\n')
    make('random.mcap', bytes(rng.randrange(256) for _ in range(4000)))
    make('magic_then_junk.mcap', MAGIC + bytes(rng.randrange(256) for _ in range(4000)))
    make('emptydir', kind='dir')
    (make('dir_with_text', kind='dir') / 'readme.txt').write_text('x')
    (make('bad_yaml', kind='dir') / 'metadata.yaml').write_text(': : [unclosed\n')
    (make('binary_yaml', kind='dir') / 'metadata.yaml').write_bytes(b'\xff\xfe\x00junk')
    yaml_only = make('yaml_only', kind='dir')
    shutil.copy(flight['bag'] / 'metadata.yaml', yaml_only)
    cases['missing'] = tmp_path / 'missing'
    expected = {
        'notes.txt': r'is not an MCAP file \(starts with',
        'empty.mcap': r'is an empty file \(0 bytes\)',
        'text.mcap': r'is not an MCAP file',
        'random.mcap': r'is not an MCAP file',
        'magic_then_junk.mcap': r'not a readable MCAP file: no header record after the '
                                r'magic \(torn .* record at byte 8',
        'emptydir': r'is not a bag: no metadata.yaml and no .mcap file',
        'dir_with_text': r'is not a bag: no metadata.yaml and no .mcap file',
        'bad_yaml': r'is not a readable bag: metadata.yaml is unreadable \(.+\) and there is '
                    r'no .mcap file',
        'binary_yaml': r'is not a readable bag: metadata.yaml is unreadable',
        'yaml_only': r'metadata.yaml lists files that are missing',
        'missing': r'no such bag: .* does not exist',
    }
    for name, path in cases.items():
        with pytest.raises(ScoreError, match=expected[name]):
            score_bag(path)
    scores, problems = score_bags([*cases.values(), flight['bag']])
    assert len(scores) == 1 and scores[0]['mse'] == flight['score']['mse']
    assert [p['bag'] for p in problems] == [str(p) for p in cases.values()]
    assert all(not p['scored'] and '\n' not in p['reason'] for p in problems)


def test_run_scores_of_a_flight_aborted_before_its_first_step(flight, tmp_path):
    """The launcher always gets a score.json, even when the bag holds nothing to score."""
    from quad_bringup.evaluate.score import format_table, write_run_scores
    reader = open_bag(flight['bag'])
    bag = tmp_path / 'run' / 'flight'
    with BagWriter(bag) as w:                  # topics announced, no step recorded
        for topic, type_name in reader.topics.items():
            w.add_topic(topic, type_name, qos_yaml())
        w.add_metadata('quad_run', reader.metadata('quad_run'))
    score = write_run_scores(tmp_path / 'run', bag)
    assert json.loads((tmp_path / 'run' / 'score.json').read_text()) == score
    assert score['outcome'] == 'aborted' and score['steps'] == 0 and score['mse'] == {}
    assert score['case'] == 'A' and score['seed'] == 1 and score['feedback'] == 'smo'
    assert len(score['problems']) == 1 and 'nothing to score' in score['problems'][0]
    assert 'MSE, case A, seed 1 (aborted)' in format_table(score)
    score = write_run_scores(tmp_path / 'run', tmp_path / 'no-bag')
    assert score['case'] is None and 'does not exist' in score['problems'][0]
