"""`quad study`: the paper's comparison (Table 4) measured on our plant, and what each
MLNN ingredient adds.

    ros2_ws/run quad study [--out study] [--seeds 1-5] [--duration 100] [--workers 2]
                           [--scheduler ADDRESS] [--bag] [--quiet]

Every flight is a task of `quad sweep`'s engine (`sweep.run_sweep`: Dask, by default a
LocalCluster on 127.0.0.1) on the in-process engine (the graph's core classes in the
graph's order), scored from its messages as they are sent, without a bag (`--bag` writes
each flight's bag too), into its run folder `OUT/flights/<group>-<case>-<seed>/`.
Statistics over seeds are `summary.summarise`'s, per group of flights: every flight
counts, its outcome counted beside (the rule and why: evaluate/summary.py). Writes
study.json (every flight's score with its job, each group's summary, the failed flights)
and study.md (the tables docs/results.md quotes):
- per case A/B/C: MSE per state and observer, mean and sample spread over seeds, beside
  the paper's Table 4, on flights the EKF flies (the one observer that flies all three
  cases); the measurement row; tracking RMSE; control total variation;
- the same with the MLNN (the default) and with the truth oracle feeding the controller;
- cases B and C with the controller on the case's own parameters (`controller.model: case`);
- MLNN ablations on case A: literal model-free g_hat, the paper's learning rates, no
  offline training, no online adaptation, the [x_hat, u] input set.
"""
from __future__ import annotations

import copy
import json
import re
from pathlib import Path

from quad_plant.params import CASES

from ..config import check_observers, resolve, validate
from .summary import STATES, summarise
from .sweep import run_sweep

OBSERVERS = ['mlnn', 'shlnn', 'ekf', 'smo']
#: The EKF that treats the held noise as white, added as a user-class observer: what a
#: filter that ignores the hold achieves (and how users add an observer).
WHITE_EKF = 'ekf_white'
COLUMNS = OBSERVERS + [WHITE_EKF]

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


def flight_config(job: dict) -> dict:
    """The resolved configuration of one of the study's flights (see `jobs`): job['sets'] on
    the defaults, then each of job['instances'] ({name: (MODULE:CLASS, base section, changed
    keys)}) added as an observer of its own, a copy of the base section with the changes;
    job['observers'] and job['feedback'], if given, are then the flight's observers and
    feedback (an instance may feed), checked like any configuration."""
    cfg = resolve(None, job['sets'], case=job['case'], seed=job['seed'],
                  duration_s=job['duration_s'])
    instances = dict(job.get('instances') or {})
    if job.get('white_ekf'):
        instances[WHITE_EKF] = ('quad_observers.ekf:ExtendedKalmanFilter', 'ekf',
                                {'noise_model': 'white'})
    for name, (class_spec, base, changes) in instances.items():
        cfg[name] = dict(copy.deepcopy(cfg[base]), **copy.deepcopy(changes))
        cfg['run']['observers'].append(name)
        cfg['run']['observer_classes'][name] = class_spec
    if job.get('observers'):
        cfg['run']['observers'] = list(job['observers'])
    if job.get('feedback'):
        cfg['controller']['feedback'] = job['feedback']
    if instances or job.get('observers') or job.get('feedback'):
        validate(cfg)
        check_observers(cfg)
    return cfg


def run_folder_name(job: dict) -> str:
    """`<group>-<case>-<seed>`, the group in lower-case words joined by '-'."""
    group = re.sub(r'[^a-z0-9]+', '-', job['group'].lower()).strip('-')
    return f"{group}-{job['case']}-{job['seed']}"


TABLE = 'table 4 (EKF feedback)'


def jobs(seeds, duration_s) -> list[dict]:
    """Table 4's flights are flown by the EKF, the one observer that flies all three cases;
    the MLNN-fed flights (the default) are reported beside them."""
    out = []
    everyone = [f'run.observers=[{",".join(OBSERVERS)}]']

    def job(group, case, seed, sets, **extra):
        out.append(dict(group=group, case=case, seed=seed, duration_s=duration_s,
                        sets=everyone + sets, **extra))

    for case in CASES:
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


def summaries_by_group(scores: list[dict]) -> dict:
    """{group: summary.summarise of the group's scores} (each score carries its 'job')."""
    groups: dict[str, list] = {}
    for score in scores:
        groups.setdefault(score['job']['group'], []).append(score)
    return {group: summarise(group_scores) for group, group_scores in groups.items()}


def _flights(group_summary: dict, case: str) -> dict:
    """The case's flights entry of a group (a study group has one feedback observer)."""
    (entry,) = group_summary['flights'][case].values()
    return entry


def _outcomes(entry: dict) -> str:
    return ', '.join(f'{n} {k}' for k, n in sorted(entry['outcomes'].items()) if n)


def _mean(stat: dict | None, fmt: str) -> str:
    return '–' if stat is None else format(stat['mean'], fmt)


def _mean_sd(stat: dict | None, fmt: str, sd_fmt: str) -> str:
    if stat is None:
        return '–'
    mean = format(stat['mean'], fmt)
    return mean if stat['sd'] is None else f"{mean} ± {format(stat['sd'], sd_fmt)}"


def markdown(summaries: dict) -> str:
    lines = []
    main = summaries.get(TABLE)
    for case in (main['cases'] if main else ()):
        mse = main['mse'].get(case, {})
        lines += [f'### Case {case}: MSE, mean ± sample spread over '
                  f'{_flights(main, case)["n"]} seeds (paper Table 4 in brackets), EKF '
                  'feeding the controller', '',
                  '| state | ' + ' | '.join(COLUMNS + ['measurement']) + ' |',
                  '|---|' + '---|' * (len(COLUMNS) + 1)]
        for j, st in enumerate(STATES):
            cells = []
            for name in COLUMNS + ['measurement']:
                paper = PAPER_TABLE_4.get(name, {}).get(case)
                cells.append(_mean_sd((mse.get(name) or {}).get(st), '.2e', '.1e')
                             + (f' [{paper[j]:.2e}]' if paper else ''))
            lines.append(f'| {st} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    lines += ['### Tracking and control effort (mean ± spread over seeds)', '',
              '| flights | case | outcomes | tracking RMSE 3D (m) | TV U1 | TV U2 | TV U3 | TV U4 |',
              '|---|---|---|---|---|---|---|---|']
    for group in sorted(summaries):
        if group.startswith('ablation'):
            continue
        for case in summaries[group]['cases']:
            entry = _flights(summaries[group], case)
            tracking = (entry['tracking_rmse'] or {}).get('xyz')
            tv = entry['control_total_variation'] or {}
            lines.append(f'| {group} | {case} | {_outcomes(entry)} | '
                         + _mean_sd(tracking, '.3f', '.3f') + ' | '
                         + ' | '.join(_mean(tv.get(u), '.3g') for u in ('U1', 'U2', 'U3', 'U4'))
                         + ' |')
    for title, group in (
            ('Observer MSE (mean over every flight, a diverged one up to its divergence), '
             'MLNN feeding the controller', 'MLNN feedback (default)'),
            ('Observer MSE, the truth oracle feeding the controller', 'truth-oracle feedback'),
            ('Cases B and C with the controller on the case parameters (EKF feedback)',
             'controller on case parameters (EKF feedback)')):
        lines += ['', f'### {title}', '', '| case | observer | ' + ' | '.join(STATES) + ' |',
                  '|---|---|' + '---|' * 6]
        summary = summaries.get(group)
        for case in (summary['cases'] if summary else ()):
            for name in OBSERVERS + ['measurement']:
                row = summary['mse'].get(case, {}).get(name) or {}
                lines.append(f'| {case} | {name} | ' + ' | '.join(
                    _mean(row.get(st), '.2e') for st in STATES) + ' |')
    lines += ['', '### MLNN ablations, case A (SMO feeding the controller, so every variant '
              'sees the same flight)', '',
              '| variant | outcomes | ' + ' | '.join(STATES) + ' |', '|---|---|' + '---|' * 6]
    for label in ABLATIONS:
        summary = summaries.get(f'ablation: {label}')
        if summary is None or 'A' not in summary['cases']:
            continue
        row = summary['mse'].get('A', {}).get('mlnn') or {}
        lines.append(f'| {label} | {_outcomes(_flights(summary, "A"))} | ' + ' | '.join(
            _mean(row.get(st), '.2e') for st in STATES) + ' |')
    return '\n'.join(lines) + '\n'


def fly_jobs(planned: list[dict], out, scheduler, workers: int, show_progress: bool,
             label: str) -> tuple[dict, list[dict], dict]:
    """The studies' common run (`quad study --tuned`, `--wind-gains`, `--ablation`): each job
    (`flight_config`'s) flown on the sweep's engine, in-process and bagless, into
    OUT/flights/<run_folder_name>/. Returns the sweep's result, the flown jobs' scores in the
    order of `planned`, each with its job (its instances left out: the overlays are recorded
    beside) and its run folder's name as 'bag', and the flights' configurations by name."""
    todo = {run_folder_name(job): job for job in planned}
    if len(todo) != len(planned):
        raise ValueError(f'{label}: two flights would share a run folder')
    configs = {name: flight_config(job) for name, job in todo.items()}
    tasks = [{'name': name, 'config': configs[name], 'engine': 'inprocess', 'bag': False,
              'shared_dir': None} for name in todo]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sweep = run_sweep(tasks, out / 'flights', scheduler, workers, show_progress=show_progress,
                      label=label)
    flown = {r['name']: r['score'] for r in sweep['results']}
    scores = [dict(flown[name], bag=name,
                   job=copy.deepcopy({k: v for k, v in job.items() if k != 'instances'}))
              for name, job in todo.items() if name in flown]
    return sweep, scores, configs


def run_study(seeds: list[int], duration_s: float, out, workers: int,
              scheduler: str | None = None, bag: bool = False,
              show_progress: bool = True) -> dict:
    """Flies the study (`jobs`) on the sweep's engine, writes OUT/flights/<name>/ (one run
    folder per flight), OUT/study.json and OUT/study.md; returns study.json's content."""
    out = Path(out)
    planned = jobs(seeds, duration_s)
    todo = {run_folder_name(job): job for job in planned}
    if len(todo) != len(planned):      # pragma: no cover - the groups' names are distinct
        raise ValueError('two of the study\'s flights would share a run folder')
    tasks = [{'name': name, 'config': flight_config(job), 'engine': 'inprocess', 'bag': bag,
              'shared_dir': None} for name, job in todo.items()]
    out.mkdir(parents=True, exist_ok=True)
    sweep = run_sweep(tasks, out / 'flights', scheduler, workers,
                      show_progress=show_progress, label='quad study')
    flown = {r['name']: r['score'] for r in sweep['results']}
    named = [(name, dict(flown[name], job=job)) for name, job in todo.items() if name in flown]
    scores = [score for _, score in named]                  # in the order of `jobs`
    summaries = summaries_by_group([dict(score, bag=name) for name, score in named])
    study = {'flights': scores, 'summary': summaries, 'failures': sweep['failures']}
    (out / 'study.json').write_text(json.dumps(study, indent=1, sort_keys=True) + '\n')
    (out / 'study.md').write_text(markdown(summaries))
    return study
