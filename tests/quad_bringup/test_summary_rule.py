"""The one aggregation over seeds (evaluate.summary.summarise), as `quad study` uses it:
every scored flight counts whatever its outcome, the outcomes counted beside; the 3D
tracking RMSE per flight; the study's tables built from it."""
from __future__ import annotations

import math
import re

import numpy as np

from quad_bringup.evaluate import study
from quad_bringup.evaluate.summary import STATES, summarise


def _score(case, seed, outcome, mse_scale, tracking=(0.3, 0.4, 1.2), feedback='ekf'):
    mse = {name: {st: mse_scale * (1 + i) for i, st in enumerate(STATES)} | {'n': 100}
           for name in study.COLUMNS + ['measurement']}
    x, y, z = tracking
    return {'case': case, 'seed': seed, 'feedback': feedback, 'outcome': outcome, 'mse': mse,
            'tracking_rmse': {'x': x, 'y': y, 'z': z, 'psi': 0.1, 'window': [10.0, 20.0]},
            'control': {u: {'total_variation': 10.0 * seed, 'rms': 1.0}
                        for u in ('U1', 'U2', 'U3', 'U4')}, 'events': []}


def test_diverged_flights_count_with_their_outcome_beside():
    scores = [_score('B', 1, 'completed', 1e-3), _score('B', 2, 'diverged', 5e-1),
              _score('B', 3, 'completed', 2e-3)]
    summary = summarise(scores)
    cell = summary['mse']['B']['mlnn']['x']
    assert cell['n'] == 3 and summary['mse']['B']['mlnn']['seeds'] == [1, 2, 3]
    assert cell['mean'] == (1e-3 + 5e-1 + 2e-3) / 3
    assert cell['max'] == 5e-1                        # the diverged flight is in
    flights = summary['flights']['B']['ekf']
    assert flights['outcomes'] == {'completed': 2, 'diverged': 1, 'aborted': 0}
    assert flights['control_total_variation']['U1']['n'] == 3


def test_position_tracking_rmse_per_flight():
    scores = [_score('A', 1, 'completed', 1e-3, (0.3, 0.4, 1.2)),
              _score('A', 2, 'completed', 1e-3, (1.0, 2.0, 2.0))]
    xyz = summarise(scores)['flights']['A']['ekf']['tracking_rmse']['xyz']
    assert xyz['min'] == 1.3 and xyz['max'] == 3.0 and xyz['mean'] == 2.15
    assert math.isclose(xyz['sd'], float(np.std([1.3, 3.0], ddof=1)), rel_tol=1e-15)


def test_study_tables_from_the_summaries():
    scores = []
    for seed in (1, 2):
        for group, feedback in ((study.TABLE, 'ekf'), ('MLNN feedback (default)', 'mlnn')):
            outcome = 'diverged' if (group != study.TABLE and seed == 2) else 'completed'
            scores.append(dict(_score('A', seed, outcome, 1e-3 * seed, feedback=feedback),
                               job={'group': group, 'case': 'A', 'seed': seed}))
    scores.append(dict(_score('A', 1, 'completed', 1e-3, feedback='smo'),
                       tracking_rmse={}, job={'group': 'ablation: no online adaptation',
                                              'case': 'A', 'seed': 1}))
    summaries = study.summaries_by_group(scores)
    assert set(summaries) == {study.TABLE, 'MLNN feedback (default)',
                              'ablation: no online adaptation'}
    text = study.markdown(summaries)
    assert '### Case A: MSE, mean ± sample spread over 2 seeds' in text
    # x of mlnn: seeds 1 and 2 at 1e-3 and 2e-3: mean 1.5e-3, sd 7.1e-4; the paper beside
    assert '| x | 1.50e-03 ± 7.1e-04 [1.60e-03] |' in text
    assert '| MLNN feedback (default) | A | 1 completed, 1 diverged | 1.300 ± 0.000 |' in text
    assert '| table 4 (EKF feedback) | A | 2 completed |' in text
    # the MLNN-fed table averages both flights, the diverged one included
    assert '| A | mlnn | 1.50e-03 | 3.00e-03 |' in text
    # one flight: no spread; no tracking (a flight shorter than the window): a dash
    assert '| no online adaptation | 1 completed | 1.00e-03 |' in text


def test_study_flights_have_distinct_run_folders():
    jobs = study.jobs([1, 2, 3, 4, 5], 100.0)
    assert len(jobs) == 85
    names = [study.run_folder_name(job) for job in jobs]
    assert len(set(names)) == len(names)
    assert 'table-4-ekf-feedback-A-1' in names
    assert all(re.fullmatch(r'[a-z0-9]+(-[a-z0-9]+)*-[ABC]-[1-5]', n) for n in names), names


def test_white_ekf_is_added_to_the_table_flights():
    job = next(j for j in study.jobs([1], 1.0) if j.get('white_ekf'))
    cfg = study.flight_config(job)
    assert study.WHITE_EKF in cfg['run']['observers']
    assert cfg[study.WHITE_EKF]['noise_model'] == 'white'
    assert cfg['controller']['feedback'] == 'ekf' and cfg['run']['duration_s'] == 1.0
