"""`quad study` and `quad sweep --no-bag`: many in-process flights on the sweep's Dask
engine (a LocalCluster on 127.0.0.1), scored without bags, summarised by the one
aggregation over seeds."""
from __future__ import annotations

import json

from graphutil import quad

from quad_bringup.evaluate import study as S


def test_quad_study_flies_every_group_without_bags(tmp_path):
    out = tmp_path / 'study'
    proc = quad('study', '--seeds', '1', '--duration', '0.1', '--workers', '1', '--quiet',
                '--out', out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads((out / 'study.json').read_text())
    assert doc['failures'] == []
    planned = S.jobs([1], 0.1)
    assert [f['job'] for f in doc['flights']] == planned          # in the order of the jobs
    for flight in doc['flights']:
        folder = out / 'flights' / S.run_folder_name(flight['job'])
        score = json.loads((folder / 'score.json').read_text())
        assert dict(score, job=flight['job']) == flight
        assert score['steps'] == 20 and not (folder / 'flight').exists()
    assert set(doc['summary']) == {job['group'] for job in planned}
    table = doc['summary'][S.TABLE]
    assert table['cases'] == ['A', 'B', 'C']
    assert set(table['observers']) == set(S.COLUMNS + ['measurement'])
    text = (out / 'study.md').read_text()
    assert proc.stdout == text + '\n'                             # printed as written
    for heading in ('### Case A: MSE, mean ± sample spread over 1 seeds',
                    '### Tracking and control effort', '### Observer MSE (mean over every '
                    'flight', '### MLNN ablations, case A'):
        assert heading in text, heading


def test_sweep_without_bags_and_the_refusals(tmp_path):
    out = tmp_path / 'sweep'
    proc = quad('sweep', '--engine', 'inprocess', '--no-bag', '--cases', 'A', '--seeds', '1-2',
                '--duration', '0.1', '--feedback', 'smo', '--workers', '1', '--quiet',
                '--out', out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in out.iterdir()) == ['A-1-smo', 'A-2-smo', 'summary.json',
                                                      'table.md']
    assert not any((out / run / 'flight').exists() for run in ('A-1-smo', 'A-2-smo'))
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['runs'] == {'A-1-smo': 'completed', 'A-2-smo': 'completed'}

    refused = quad('sweep', '--no-bag', '--out', tmp_path / 'graph', check=False)
    assert refused.returncode == 2
    assert '--no-bag needs --engine inprocess' in refused.stderr
    refused = quad('study', '--seeds', '5-1', '--out', tmp_path / 'bad', check=False)
    assert refused.returncode == 2 and "range '5-1' runs from high to low" in refused.stderr
    assert not (tmp_path / 'graph').exists() and not (tmp_path / 'bad').exists()
