"""The paper's comparison (Table 4) measured on our plant, and what each MLNN ingredient adds.

    ros2_ws/run python -m quad_bringup.evaluate.study --out study/ [--seeds 1-5] [--workers 2]

Flights run on the in-process engine (the graph's core classes in the graph's order) in a
process pool, each scored by the same scorer as a bag (`FlightData.from_record`). Writes
study.json (every flight's score) and study.md (the tables the README quotes):
- per case A/B/C: MSE per state and observer, mean and sample spread over seeds, beside
  the paper's Table 4, on flights the EKF flies (the one observer that flies all three
  cases); the measurement row; tracking RMSE; control total variation;
- the same with the MLNN (the default) and with the truth oracle feeding the controller;
- cases B and C with the controller on the case's own parameters (`controller.model: case`);
- MLNN ablations on case A: literal model-free g_hat, the paper's learning rates, no
  offline training, no online adaptation, the [x_hat, u] input set.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from ..config import resolve
from .score import FlightData, score_flight

OBSERVERS = ['mlnn', 'shlnn', 'ekf', 'smo']
#: The EKF that treats the held noise as white, added as a user-class observer: what a
#: filter that ignores the hold achieves (and how users add an observer).
WHITE_EKF = 'ekf_white'
COLUMNS = OBSERVERS + [WHITE_EKF]
STATES = ('x', 'y', 'z', 'phi', 'theta', 'psi')

#: Table 4 of the paper: observer -> case -> state -> MSE.
PAPER_TABLE_4 = {
    'smo': {'A': [6.25e-2, 3.5e-2, 1.01e-3, 3.8e-2, 4.01e-2, 3.2e-2],
            'B': [7.05e-1, 4.56e-1, 2.03e-3, 3.1e-1, 2.6e-1, 2.1e-1],
            'C': [9.35e-1, 4.89e-1, 2.6e-3, 2.55e-1, 2.02e-1, 1.25e-1]},
    'mlnn': {'A': [1.6e-3, 2.01e-3, 3.08e-4, 1.75e-3, 1.3e-3, 3.6e-4],
             'B': [5.2e-3, 3.8e-3, 6.2e-4, 3.1e-3, 2.5e-3, 4.6e-4],
             'C': [7.6e-2, 2.6e-2, 9.08e-4, 3.8e-3, 4.8e-3, 7.3e-4]},
    'shlnn': {'A': [2.2e-2, 1.4e-2, 8.1e-4, 1.6e-2, 2.6e-3, 3.5e-3],
              'B': [3.8e-2, 2.3e-2, 9.2e-4, 5.2e-2, 5.2e-3, 5.7e-3],
              'C': [5.8e-2, 3.5e-2, 1.3e-3, 7.6e-2, 7.7e-2, 6.6e-2]},
}

ABLATIONS = {
    'default (paper inputs, nominal prior, trained, adapting at 1e-3 x Table 3)': [],
    'literal eq. (10): model-free g_hat': ['mlnn.model_prior=none'],
    "Table 3's rates unscaled (rate_scale 1)": ['mlnn.rate_scale=1.0'],
    'no offline training (small random weights)': ['mlnn.weights=none'],
    'no online adaptation': ['mlnn.adapt=false'],
    '[x_hat, u] inputs (eq. 6), model-free': ['mlnn.input_set=state', 'mlnn.model_prior=none'],
}


def flight_score(job: dict) -> dict:
    from ..engine.inprocess import fly
    cfg = resolve(None, job['sets'], case=job['case'], seed=job['seed'],
                  duration_s=job['duration_s'])
    if job.get('white_ekf'):
        cfg[WHITE_EKF] = dict(cfg['ekf'], noise_model='white')
        cfg['run']['observers'].append(WHITE_EKF)
        cfg['run']['observer_classes'][WHITE_EKF] = 'quad_observers.ekf:ExtendedKalmanFilter'
    record = fly(copy.deepcopy(cfg))
    score = score_flight(FlightData.from_record(record, cfg))
    score['job'] = job
    return score


TABLE = 'table 4 (EKF feedback)'


def jobs(seeds, duration_s) -> list[dict]:
    """Table 4's flights are flown by the EKF, the one observer that flies all three cases;
    the MLNN-fed flights (the default) are reported beside them."""
    out = []
    everyone = [f'run.observers=[{",".join(OBSERVERS)}]']

    def job(group, case, seed, sets, **extra):
        out.append(dict(group=group, case=case, seed=seed, duration_s=duration_s,
                        sets=everyone + sets, **extra))

    for case in 'ABC':
        for seed in seeds:
            job(TABLE, case, seed, ['controller.feedback=ekf'], white_ekf=True)
            job('MLNN feedback (default)', case, seed, ['controller.feedback=mlnn'])
            job('truth-oracle feedback', case, seed,
                ['run.truth_oracle=true', 'controller.feedback=truth'])
            if case != 'A':
                job('controller on case parameters (EKF feedback)', case, seed,
                    ['controller.feedback=ekf', 'controller.model=case'])
    for label, sets in ABLATIONS.items():
        for seed in seeds:
            out.append(dict(group=f'ablation: {label}', case='A', seed=seed,
                            duration_s=duration_s,
                            sets=['run.observers=[mlnn,smo]', 'controller.feedback=smo'] + sets))
    return out


def _stats(values):
    a = np.array(values, dtype=float)
    spread = float(a.std(ddof=1)) if len(a) > 1 else float('nan')
    return float(a.mean()), spread


def summarise(scores: list[dict]) -> dict:
    groups: dict = {}
    for s in scores:
        job = s['job']
        g = groups.setdefault(job['group'], {}).setdefault(job['case'], [])
        g.append(s)
    summary = {}
    for group, cases in groups.items():
        for case, all_flights in cases.items():
            # statistics over the completed flights; the outcomes say how many that is
            flights = [f for f in all_flights if f['outcome'] == 'completed'] or all_flights
            outcomes = {}
            for f in all_flights:
                outcomes[f['outcome']] = outcomes.get(f['outcome'], 0) + 1
            entry = {'n': len(flights), 'outcomes': outcomes, 'mse': {},
                     'tracking_rmse_3d': _stats([np.sqrt(sum(f['tracking_rmse'][k] ** 2
                                                             for k in 'xyz'))
                                                 for f in flights if f['tracking_rmse']]),
                     'control_tv': {u: _stats([f['control'][u]['total_variation']
                                               for f in flights])
                                    for u in ('U1', 'U2', 'U3', 'U4')}}
            names = sorted(set.intersection(*[set(f['mse']) for f in flights]))
            for name in names:
                entry['mse'][name] = {st: _stats([f['mse'][name][st] for f in flights])
                                      for st in STATES}
            summary.setdefault(group, {})[case] = entry
    return summary


def markdown(summary: dict) -> str:
    lines = []
    main = summary.get(TABLE, {})
    for case in sorted(main):
        entry = main[case]
        lines += [f'### Case {case}: MSE, mean ± sample spread over {entry["n"]} seeds '
                  f'(paper Table 4 in brackets), EKF feeding the controller', '',
                  '| state | ' + ' | '.join(COLUMNS + ['measurement']) + ' |',
                  '|---|' + '---|' * (len(COLUMNS) + 1)]
        for j, st in enumerate(STATES):
            cells = []
            for name in COLUMNS + ['measurement']:
                mean, spread = entry['mse'][name][st]
                paper = PAPER_TABLE_4.get(name, {}).get(case)
                cells.append(f'{mean:.2e} ± {spread:.1e}' + (f' [{paper[j]:.2e}]' if paper else ''))
            lines.append(f'| {st} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    lines += ['### Tracking and control effort (mean ± spread over seeds)', '',
              '| flights | case | outcomes | tracking RMSE 3D (m) | TV U1 | TV U2 | TV U3 | TV U4 |',
              '|---|---|---|---|---|---|---|---|']
    for group in sorted(summary):
        if group.startswith('ablation'):
            continue
        for case, entry in sorted(summary[group].items()):
            tv = entry['control_tv']
            outcomes = ', '.join(f'{n} {k}' for k, n in sorted(entry['outcomes'].items()))
            lines.append(f'| {group} | {case} | {outcomes} | '
                         f'{entry["tracking_rmse_3d"][0]:.3f} ± {entry["tracking_rmse_3d"][1]:.3f} | '
                         + ' | '.join(f'{tv[u][0]:.3g}' for u in ('U1', 'U2', 'U3', 'U4')) + ' |')
    for title, group in (
            ('Observer MSE (mean over completed flights), MLNN feeding the controller',
             'MLNN feedback (default)'),
            ('Observer MSE, the truth oracle feeding the controller', 'truth-oracle feedback'),
            ('Cases B and C with the controller on the case parameters (EKF feedback)',
             'controller on case parameters (EKF feedback)')):
        lines += ['', f'### {title}', '', '| case | observer | ' + ' | '.join(STATES) + ' |',
                  '|---|---|' + '---|' * 6]
        for case, entry in sorted(summary.get(group, {}).items()):
            for name in OBSERVERS + ['measurement']:
                lines.append(f'| {case} | {name} | ' + ' | '.join(
                    f'{entry["mse"][name][st][0]:.2e}' for st in STATES) + ' |')
    lines += ['', '### MLNN ablations, case A (SMO feeding the controller, so every variant '
              'sees the same flight)', '',
              '| variant | outcomes | ' + ' | '.join(STATES) + ' |', '|---|---|' + '---|' * 6]
    for label in ABLATIONS:
        source = summary.get(f'ablation: {label}', {}).get('A')
        if source is None:
            continue
        outcomes = ', '.join(f'{n} {k}' for k, n in sorted(source['outcomes'].items()))
        lines.append(f'| {label} | {outcomes} | ' + ' | '.join(
            f'{source["mse"]["mlnn"][st][0]:.2e}' for st in STATES) + ' |')
    return '\n'.join(lines) + '\n'


def _seeds(text: str) -> list[int]:
    if '-' in text:
        a, b = text.split('-')
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(',')]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m quad_bringup.evaluate.study', description=__doc__)
    parser.add_argument('--out', default='study')
    parser.add_argument('--seeds', default='1-5')
    parser.add_argument('--duration', type=float, default=100.0)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args(argv)
    seeds = _seeds(args.seeds)
    todo = jobs(seeds, args.duration)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scores = []
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for i, score in enumerate(pool.map(flight_score, todo), start=1):
            scores.append(score)
            print(f'\rstudy: {i}/{len(todo)} flights', end='', file=sys.stderr, flush=True)
    print(file=sys.stderr)
    summary = summarise(scores)
    (out / 'study.json').write_text(json.dumps({'flights': scores, 'summary': summary},
                                               indent=1, sort_keys=True) + '\n')
    (out / 'study.md').write_text(markdown(summary))
    print(markdown(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
