"""`quad study --ablation`: what the MLNN's network, its training and its adaptation add, at
equal observer poles, on the same flights, beside the analytic noise floor (issue 24).

    ros2_ws/run quad study --ablation [--seeds 101-120] [--duration 50] [--cases A,B,C]
        [--set KEY=VALUE ...] [--out ablation] [--workers 2 | --scheduler ADDRESS]

The issue's size is 50 s flights on the held-out seeds 101-120 (--duration defaults to
100 s, as for every `quad study`; the value given is the value flown). One flight per case
and seed (`jobs`): the EKF feeds the controller and every variant (VARIANTS) observes it,
so the variants see the very same measurements (paired within the flight). Every variant
has the same poles, the configured mlnn.observer_poles (after --set): the NN instances copy
the mlnn section, shlnn gets the same observer_poles, and the SMO's linear part the same
double poles, l1 = 2 omega, l2 = omega^2 (its switching terms k1, k2 as configured).

Statistics (evaluate/paired.py): compare_scores on ln MSE per state and case for the
PAIRS, one Holm family over all of them. The noise floor: per variant and state the
analytic floor of its linear part on the plant's held noise
(quad_observers.noise_floor.observer_floors, the fraction times the noise variance) beside
the measured mean MSE per case, and the figure OUT/noise-floor.png.

Writes OUT/ablation.json (the flights' scores, the summary, the comparisons, the floors,
the wall time, the flight count), OUT/ablation.md, OUT/noise-floor.png and
OUT/flights/<run folder>/ (the sweep's score files per flight, no bags).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from quad_plant.params import CASES

from ..config import ConfigError, resolve
from .paired import compare_scores
from .summary import STATES, summarise
from .sweep import parse_seeds, report_failures

ABLATION_SEEDS = '101-120'
GROUP = 'ablation (EKF feedback)'
FEEDBACK = 'ekf'
BASE_OBSERVERS = ('mlnn', 'shlnn', 'ekf', 'smo')
MLNN_CLASS = 'quad_observers.nn_observer:MLNNObserver'
_NO_FILE = {'weights_sha256': ''}
#: The MLNN instances: copies of the (configured) mlnn section with these changes.
INSTANCES = {
    'mlnn_frozen': {'adapt': False},
    'mlnn_untrained': dict(_NO_FILE, weights='none'),
    'mlnn_zero': dict(_NO_FILE, weights='zero'),
    'luenberger': dict(_NO_FILE, weights='zero', adapt=False),
    'luenberger_free': dict(_NO_FILE, weights='zero', adapt=False, model_prior='none'),
}
#: Every variant of a flight, in the tables' order, and what it is.
VARIANTS = {
    'mlnn': 'the MLNN: shipped (trained) weights, adapting',
    'mlnn_frozen': 'the MLNN, shipped weights, adapt false',
    'mlnn_untrained': 'the MLNN from small random weights (weights none), adapting',
    'mlnn_zero': 'the MLNN from all-zero weights (weights zero), adapting',
    'luenberger': 'weights zero, adapt false: the Luenberger observer on the nominal model',
    'luenberger_free': 'weights zero, adapt false, model_prior none: the double integrator',
    'shlnn': 'the SHLNN: shipped weights, adapting',
    'smo': 'the SMO, linear part at the same double poles',
    'ekf': 'the EKF (feeds the controller; for scale)',
}
#: The paired comparisons (a, b): what each tells.
PAIRS = {
    ('mlnn', 'luenberger'): 'what the network adds',
    ('mlnn', 'mlnn_frozen'): 'what adaptation adds',
    ('mlnn_frozen', 'luenberger'): 'what the offline network adds',
    ('mlnn', 'mlnn_untrained'): 'what training adds',
    ('mlnn_zero', 'luenberger'): 'adapting from zero',
    ('luenberger', 'luenberger_free'): 'what the nominal model adds',
    ('mlnn', 'shlnn'): 'MLNN against SHLNN',
    ('mlnn', 'smo'): 'MLNN against SMO',
}
_CASE_MARKERS = {'A': 'o', 'B': 's', 'C': '^'}


def _set_list(values) -> str:
    return '[' + ','.join(repr(float(v)) for v in values) + ']'


def configured_poles(sets=()) -> list[float]:
    """The configured mlnn.observer_poles after `sets` (the defaults' otherwise): 6 positive
    numbers. ConfigError for a configuration that does not resolve (every observer is built
    once: a bad section, weights trained at other poles) or poles that are not 6 positive
    numbers."""
    from quad_observers.base import config_numbers
    cfg = resolve(None, list(sets))
    try:
        return config_numbers(dict(cfg['mlnn'], name='mlnn'), 'observer_poles', 6,
                              positive=True)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def flight_sets(poles, sets=()) -> list[str]:
    """The --set assignments of every flight: the user's, then the ablation's (the four
    built-in observers, the EKF feeding, the SHLNN and the SMO's linear part at `poles`)."""
    return list(sets) + [
        f'run.observers=[{",".join(BASE_OBSERVERS)}]', f'controller.feedback={FEEDBACK}',
        f'shlnn.observer_poles={_set_list(poles)}',
        f'smo.l1={_set_list(2.0 * w for w in poles)}',
        f'smo.l2={_set_list(w * w for w in poles)}']


def jobs(seeds, duration_s, cases=CASES, sets=()) -> list[dict]:
    """One evaluate.study.flight_config job per case and seed, carrying every variant."""
    poles = configured_poles(sets)
    instances = {name: (MLNN_CLASS, 'mlnn', changes) for name, changes in INSTANCES.items()}
    return [dict(group=GROUP, case=case, seed=seed, duration_s=duration_s,
                 sets=flight_sets(poles, sets), instances=instances, poles=poles)
            for case in cases for seed in seeds]


def parse_cases(text) -> tuple[str, ...]:
    """--cases 'A,B' -> ('A', 'B'); ConfigError for anything but A, B, C (each once)."""
    cases = tuple(c.strip().upper() for c in str(text).replace(',', ' ').split() if c.strip())
    if not cases or any(c not in CASES for c in cases) or len(set(cases)) != len(cases):
        raise ConfigError(f'--cases expects some of A, B, C (e.g. A,B), got {text!r}')
    return cases


def floors_of(cfg: dict) -> dict:
    """{variant: {state: floor}} of a flight's configuration (the variants with a floor)."""
    from quad_observers.noise_floor import observer_floors
    out = {}
    for name in VARIANTS:
        floors = observer_floors(cfg, name)
        if floors is not None:
            out[name] = floors
    return out


def floor_rows(summary: dict, floors: dict) -> list[dict]:
    """Per variant with a floor and state: the floor (of case A's configuration, the same
    in every case unless the noise differs: then per case), and per case the mean MSE over
    seeds and the ratio mean / floor."""
    rows = []
    for name in VARIANTS:
        for state in STATES:
            row = {'observer': name, 'state': state, 'cases': {}}
            for case in summary.get('cases', []):
                floor = (floors.get(case) or {}).get(name, {}).get(state)
                stat = ((summary['mse'].get(case) or {}).get(name) or {}).get(state)
                if floor is None or stat is None:
                    continue
                row['cases'][case] = {'floor': floor, 'mse': stat['mean'], 'n': stat['n'],
                                      'ratio': stat['mean'] / floor if floor > 0 else None}
            if row['cases']:
                rows.append(row)
    return rows


# -- the markdown ---------------------------------------------------------------------------
def _ratio_cell(row: dict | None) -> str:
    if row is None:
        return '–'
    interval = row.get('ratio_ci')
    text = f"{row['ratio']:.3g}" + (f" [{interval[0]:.3g}, {interval[1]:.3g}]" if interval
                                    else '')
    p = row.get('p_holm')
    return (text + f" {row['wins_a']}/{row['n']}" + (f' p={p:.2g}' if p is not None else '')
            + (' *' if row.get('significant') else ''))


def _comparison_lines(result: dict) -> list[str]:
    rows = {(r['case'], r['a'], r['b'], r['state']): r for r in result['comparisons']}
    cases = list(dict.fromkeys(r['case'] for r in result['comparisons']))
    lines = ['### Paired comparisons (ln MSE per state, one Holm family)', '',
             'Ratio = exp(mean of ln MSE_a − ln MSE_b), the geometric mean of MSE_a / MSE_b '
             '(below 1: a lower), its 95 % Student-t interval, wins of a out of n flights, '
             f"Holm-corrected Wilcoxon p over the {result['holm_m']} p-values (* at 5 %).", '']
    for case in cases:
        lines += [f'Case {case}:', '', '| a vs b | what it tells | ' + ' | '.join(STATES) + ' |',
                  '|---|---|' + '---|' * len(STATES)]
        for (a, b), label in PAIRS.items():
            cells = [_ratio_cell(rows.get((case, a, b, s))) for s in STATES]
            lines.append(f'| {a} vs {b} | {label} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return lines


def _floor_lines(doc: dict) -> list[str]:
    cases = doc['summary'].get('cases', [])
    lines = ['### Noise floor: the analytic floor against the measured MSE', '',
             'Floor: the steady-state MSE of a perfect-model observer with the variant\'s linear '
             'gains (for the SMO its linear part l1, l2 only) on the plant\'s held noise '
             '(quad_observers/noise_floor.py), times the noise variance. Measured: mean MSE '
             'over seeds, and (in brackets) measured / floor.', '',
             '| observer | state | floor | ' + ' | '.join(f'case {c}' for c in cases) + ' |',
             '|---|---|---|' + '---|' * len(cases)]
    for row in doc['floor_table']:
        floors = {v['floor'] for v in row['cases'].values()}
        floor = f'{next(iter(floors)):.2e}' if len(floors) == 1 else 'per case'
        cells = []
        for case in cases:
            entry = row['cases'].get(case)
            cells.append('–' if entry is None else (
                f"{entry['mse']:.2e} ({entry['ratio']:.3g}×)" if entry['ratio'] is not None
                else f"{entry['mse']:.2e}"))
        lines.append(f"| {row['observer']} | {row['state']} | {floor} | " + ' | '.join(cells)
                     + ' |')
    return lines + ['', f"Figure: {doc['figure']} (beside this file).", '']


def markdown(doc: dict) -> str:
    from .tuned_study import mse_table
    poles = ', '.join(f'{w:g}' for w in doc['poles'])
    lines = [f"## MLNN ablation at equal poles [{poles}] rad/s", '',
             f"{doc['flight_count']} flights: cases {', '.join(doc['cases'])} x seeds "
             f"{_seed_text(doc['seeds'])}, {doc['duration_s']:g} s each, the EKF feeding the "
             f"controller and every variant observing the same flight; wall time "
             f"{doc['wall_s']:.0f} s" + (f" (`{doc['command']}`)" if doc.get('command') else '')
             + '.', '', '| variant | what it is |', '|---|---|']
    lines += [f'| {name} | {text} |' for name, text in VARIANTS.items()]
    lines.append('')
    summary = doc['summary']
    outcomes = {case: entry['outcomes'] for case in summary.get('cases', [])
                for entry in summary['flights'][case].values()}
    lines += ['Outcomes: ' + '; '.join(
        f"case {case}: " + ', '.join(f'{n} {k}' for k, n in sorted(o.items()) if n)
        for case, o in outcomes.items()), '']
    if doc['failures']:
        lines += ['Failed flights: ' + '; '.join(f"{f['name']} ({f['error']})"
                                                 for f in doc['failures']), '']
    lines += mse_table(summary, list(VARIANTS))
    lines += _comparison_lines(doc['comparisons'])
    lines += _floor_lines(doc)
    return '\n'.join(lines) + '\n'


def _seed_text(seeds) -> str:
    seeds = list(seeds)
    if seeds and seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f'{seeds[0]}-{seeds[-1]}'
    return ','.join(map(str, seeds))


# -- the figure -----------------------------------------------------------------------------
def figure(doc: dict, path) -> None:
    """Per state, each variant's measured MSE (mean over seeds; a marker per case) against
    its analytic floor, log-log, with the line y = x. At equal poles the variants share
    their floor: they are spread horizontally by a few per cent around it for legibility."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(13, 8), dpi=100)
    axes = fig.subplots(2, 3).ravel()
    names = [n for n in VARIANTS if any(r['observer'] == n for r in doc['floor_table'])]
    colours = {n: f'C{i}' for i, n in enumerate(names)}
    spread = {n: 1.0 + 0.12 * ((i / max(len(names) - 1, 1)) - 0.5) for i, n in enumerate(names)}
    for ax, state in zip(axes, STATES):
        rows = [r for r in doc['floor_table'] if r['state'] == state]
        xs, ys = [], []
        for row in rows:
            for case, entry in row['cases'].items():
                if not entry['floor'] > 0:
                    continue
                x = entry['floor'] * spread[row['observer']]
                ax.scatter([x], [entry['mse']], marker=_CASE_MARKERS.get(case, 'x'),
                           color=colours[row['observer']], s=28)
                xs.append(entry['floor'])
                ys.append(entry['mse'])
        if xs:
            low = min(min(xs), min(ys)) / 1.5
            high = max(max(xs), max(ys)) * 1.5
            ax.plot([low, high], [low, high], color='0.4', lw=1, ls='--')
            ax.set_xlim(min(xs) / 1.6, max(xs) * 1.6)
            ax.set_ylim(min(min(ys), min(xs)) / 1.5, high)
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_title(state)
        ax.set_xlabel('analytic floor')
        ax.set_ylabel('measured MSE')
        ax.grid(True, which='both', alpha=0.3)
    from matplotlib.lines import Line2D
    handles = [Line2D([], [], ls='', marker='o', color=colours[n], label=n) for n in names]
    handles += [Line2D([], [], ls='', marker=m, color='k', label=f'case {c}')
                for c, m in _CASE_MARKERS.items() if c in doc['cases']]
    handles.append(Line2D([], [], ls='--', color='0.4', label='y = x'))
    fig.legend(handles=handles, loc='lower center', ncol=min(len(handles), 7), fontsize=8)
    fig.suptitle(f"Measured MSE (mean over {len(doc['seeds'])} seeds) against the analytic "
                 f"noise floor, poles [{', '.join(f'{w:g}' for w in doc['poles'])}]\n"
                 'variants spread ±6 % around their common floor for legibility', fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.9, bottom=0.15, wspace=0.3, hspace=0.35)
    fig.savefig(path, format='png')


# -- running it -----------------------------------------------------------------------------
def run_ablation(seeds, duration_s, out, workers: int, scheduler=None, cases=CASES, sets=(),
                 show_progress: bool = True, command: str = '') -> dict:
    """Flies the ablation (`jobs`) on the sweep's engine (in-process, bagless, Dask on
    127.0.0.1 unless `scheduler`), writes OUT/ablation.json, OUT/ablation.md and
    OUT/noise-floor.png; returns ablation.json's content."""
    from .study import fly_jobs
    started = time.perf_counter()
    planned = jobs(seeds, duration_s, cases, sets)
    out = Path(out)
    sweep, scores, configs = fly_jobs(planned, out, scheduler, workers, show_progress,
                                      'quad study --ablation')
    floors = {}
    for cfg in configs.values():
        floors.setdefault(cfg['run']['case'], floors_of(cfg))
    summary = summarise(scores)
    doc = {'kind': 'quadsitl ablation', 'command': command, 'poles': planned[0]['poles'],
           'cases': list(cases), 'seeds': list(seeds), 'duration_s': duration_s,
           'variants': VARIANTS, 'pairs': [[a, b, label] for (a, b), label in PAIRS.items()],
           'instances': INSTANCES, 'sets': flight_sets(planned[0]['poles'], sets),
           'flights': scores, 'summary': summary,
           'comparisons': compare_scores(scores, list(PAIRS)),
           'floors': floors, 'floor_table': floor_rows(summary, floors),
           'failures': sweep['failures'], 'flight_count': len(configs),
           'sweep_wall_s': sweep['wall_s'], 'sim_s': sweep['sim_s'],
           'figure': 'noise-floor.png'}
    figure(doc, out / 'noise-floor.png')
    doc['wall_s'] = time.perf_counter() - started
    (out / 'ablation.json').write_text(json.dumps(doc, indent=1, sort_keys=True) + '\n')
    (out / 'ablation.md').write_text(markdown(doc))
    return doc


def command_text(args, cases, seeds) -> str:
    parts = ['quad study --ablation', f'--cases {",".join(cases)}',
             f'--seeds {_seed_text(seeds)}', f'--duration {args.duration:g}']
    parts += [f'--set {s}' for s in (args.set or [])]
    parts.append(f'--out {args.out}')
    return ' '.join(parts)


def run_cli(args) -> int:
    """`quad study --ablation` (cli/study.py): flies it, prints ablation.md; exit 1 if a
    flight failed. ConfigError (exit 2) with --tuned, --wind-gains or --bag, or for a
    configuration that does not resolve."""
    for flag, given in (('--tuned', getattr(args, 'tuned', None)),
                        ('--wind-gains', getattr(args, 'wind_gains', None)),
                        ('--bag', getattr(args, 'bag', False))):
        if given:
            raise ConfigError(f'--ablation takes no {flag} (its flights are the ablation\'s, '
                              'scored without bags)')
    cases = parse_cases(args.cases or ','.join(CASES))
    seeds = parse_seeds(args.seeds or ABLATION_SEEDS)
    if not (isinstance(args.duration, (int, float)) and math.isfinite(args.duration)
            and args.duration > 0):
        raise ConfigError(f'--duration must be > 0 s, got {args.duration!r}')
    doc = run_ablation(seeds, args.duration, args.out, args.workers, scheduler=args.scheduler,
                       cases=cases, sets=args.set or (), show_progress=not args.quiet,
                       command=command_text(args, cases, seeds))
    print(markdown(doc))
    return report_failures('quad study --ablation', doc, args.out)
