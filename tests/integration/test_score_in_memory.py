"""Scoring a flight from its messages in memory (`FlightData.receiving`, fed by the
in-process engine's on_message) gives exactly the score of the same flight's bag, and so
does the lean path (on_values: no CDR, issue 23), which the sweep's bagless mode flies: it
writes the run folder the bag mode writes, without the bag."""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from quad_bringup.config import ConfigError, resolve
from quad_bringup.engine.inprocess import fly
from quad_bringup.evaluate.flightdata import FlightData
from quad_bringup.evaluate.score import score_bag, score_flight, score_received
from quad_bringup.evaluate.sweep import fly_run, make_jobs

FLIGHTS = {
    # every observer, the oracle, and a user class that reports an event and returns NaN
    # (not published) while it feeds the controller: events, a fallback, a gap
    'fallback': ['run.observers=[mlnn,shlnn,ekf,smo,flaky]',
                 'run.observer_classes.flaky=observer_fixtures:FlakyObserver',
                 'controller.feedback=flaky', 'run.truth_oracle=true'],
    # a flight that leaves the envelope: the diverged event after the last step
    'diverged': ['plant.envelope.max_tilt_rad=0.02'],
}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize('name', sorted(FLIGHTS))
def test_in_memory_score_equals_the_bags(name, tmp_path):
    cfg = resolve(None, FLIGHTS[name], duration_s=2.0)
    received = FlightData.receiving(cfg)
    record = fly(copy.deepcopy(cfg), tmp_path / 'flight', on_message=received.add_message)
    from_bag = FlightData(tmp_path / 'flight')
    in_memory = score_received(received)

    assert in_memory == score_bag(tmp_path / 'flight') == score_flight(from_bag)
    assert in_memory['outcome'] == record.outcome == ('diverged' if name == 'diverged'
                                                      else 'completed')
    kinds = {e['kind'] for e in in_memory['events']}
    assert ('diverged' if name == 'diverged' else 'fallback') in kinds, kinds
    # the decoded series themselves, bit for bit
    for series in ('truth', 'measurement', 'reference', 'control'):
        assert _same(getattr(received, series), getattr(from_bag, series)), series
    assert received.estimates.keys() == from_bag.estimates.keys()
    for observer in received.estimates:
        assert _same(received.estimates[observer], from_bag.estimates[observer]), observer
    assert received.events == from_bag.events and received.feedback == from_bag.feedback
    assert received.run == from_bag.run and received.problems == from_bag.problems == []

    # the lean path: the same flight without bytes, the same series and score, bit for bit
    lean = FlightData.receiving(cfg)
    lean_record = fly(copy.deepcopy(cfg), on_message=lean.add_message,
                      on_values=lean.add_values)
    assert score_received(lean) == in_memory
    for series in ('truth', 'measurement', 'reference', 'control'):
        assert _same(getattr(lean, series), getattr(from_bag, series)), series
    assert list(lean.estimates) == list(from_bag.estimates)
    for observer in lean.estimates:
        assert _same(lean.estimates[observer], from_bag.estimates[observer]), observer
    assert lean.events == from_bag.events and lean.feedback == from_bag.feedback
    assert lean_record.events == record.events
    for key in ('truth', 'measurement', 'wind', 'rotor_speeds', 'rotor_cmd', 'control',
                'reference'):
        assert np.array_equal(getattr(lean_record, key), getattr(record, key)), key
    assert lean_record.estimates.keys() == record.estimates.keys()
    for observer, rows in record.estimates.items():    # (NaN rows: not published)
        assert np.array_equal(lean_record.estimates[observer], rows, equal_nan=True), observer


def test_the_lean_path_writes_no_bag():
    cfg = resolve(None, ['run.observers=[smo]', 'controller.feedback=smo'], duration_s=0.1)
    with pytest.raises(ValueError, match='writes no bag'):
        fly(cfg, '/nonexistent/flight', on_values=lambda *a: None)


def test_sweep_without_bag_writes_the_same_run_folder_but_the_bag(tmp_path):
    cfg = resolve(None, ['run.observers=[smo,ekf]', 'controller.feedback=smo'],
                  duration_s=2.0)
    fly_run(cfg, tmp_path / 'bag', 'inprocess')
    fly_run(cfg, tmp_path / 'nobag', 'inprocess', bag=False)
    bagged = sorted(p.relative_to(tmp_path / 'bag').as_posix()
                    for p in (tmp_path / 'bag').rglob('*') if p.is_file())
    bagless = sorted(p.relative_to(tmp_path / 'nobag').as_posix()
                     for p in (tmp_path / 'nobag').rglob('*') if p.is_file())
    assert [p for p in bagged if not p.startswith('flight/')] == bagless
    assert not (tmp_path / 'nobag' / 'flight').exists()
    for name in ('score.json', 'table.md', 'config.json', 'config.yaml'):
        assert (tmp_path / 'bag' / name).read_bytes() == (tmp_path / 'nobag' / name).read_bytes()
    assert json.loads((tmp_path / 'nobag' / 'score.json').read_text())['steps'] == 400


def test_no_bag_needs_the_inprocess_engine(tmp_path):
    with pytest.raises(ConfigError, match='--no-bag needs --engine inprocess'):
        make_jobs(cases='A', seeds='1', feedback='smo', engine='graph', duration=1.0,
                  out=str(tmp_path), no_bag=True)
    with pytest.raises(ConfigError, match='--no-bag needs --engine inprocess'):
        fly_run(resolve(None, [], duration_s=1.0), tmp_path / 'run', 'graph', bag=False)
    assert not (tmp_path / 'run').exists()
