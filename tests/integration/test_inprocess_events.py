"""The in-process engine (quad_bringup.engine.inprocess) reports observer events as the graph
does: in the record and in the bag."""
from __future__ import annotations

import copy

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly


def test_in_process_flight_reports_observer_events_as_the_graph_does(tmp_path):
    """A user observer's own event and a non-finite estimate: both reported (in the record
    and the bag), the NaN estimate not published, the flight goes on."""
    from quad_bringup.evaluate.score import score_bag
    cfg = resolve(sets=['run.observers=[flaky,smo]', 'controller.feedback=smo',
                        'run.observer_classes.flaky=observer_fixtures:FlakyObserver'],
                  duration_s=1.0)
    record = fly(copy.deepcopy(cfg), tmp_path / 'flight')
    assert record.outcome == 'completed'
    kinds = [(k, name, kind) for k, name, kind, _ in record.events]
    assert kinds == [(2, 'flaky', 'observer'), (4, 'flaky', 'nan')]
    score = score_bag(tmp_path / 'flight')
    assert [e['kind'] for e in score['events']] == ['observer', 'nan']
    assert 'hello: a user event' in score['events'][0]['detail']
    assert score['mse']['flaky']['n'] == 199                 # step 4 was not published
