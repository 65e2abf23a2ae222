"""Multi-bag summaries: many score.json dicts -> mean and spread over seeds.

Plain functions on the score dicts of :func:`quad_bringup.evaluate.score.score_bag` (no ROS here;
:func:`score_bags` imports the scorer when called). Grouping:

- MSE per (case, observer), the measurement row included as an observer;
- tracking RMSE, control total variation and outcomes per (case, feedback observer), since
  they belong to the flight, not to an observer running beside it.

Each statistic is ``{'mean', 'sd', 'min', 'max', 'n'}`` over the bags of the group: ``sd``
is the sample standard deviation (ddof = 1), ``None`` when n = 1. The case is the score's
``case`` (from the bag's stored configuration); a bag without one is grouped under ``'?'``.

Which flights count: every scored flight, whatever its outcome, with the outcomes
(completed, diverged, aborted) counted beside; a diverged or aborted flight's MSE is over
the steps it flew. An estimator comparison over seeds must not choose its sample by the
result: dropping the flights that diverged would drop them because of what the feedback
observer did, and a cell's n and seeds would then differ from row to row. So the seeds
flown are the seeds averaged, and the outcome counts say how many of them are cut short.
This one rule serves `quad score` over many bags, `quad sweep` and `quad study`.

Additive (issue 14): ``mse_rates[case][observer]``, the rate estimates' MSE (x_dot ..
psi_dot) over seeds as ``mse``'s, and ``convergence[case][observer]``: how many flights
converged, never did, or had no threshold, and the stats of t_s over those that converged.
"""
from __future__ import annotations

import math
from pathlib import Path

from quad_plant.params import CASES

SUMMARY_SCHEMA_VERSION = 1
STATES = ('x', 'y', 'z', 'phi', 'theta', 'psi')
RATE_STATES = ('x_dot', 'y_dot', 'z_dot', 'phi_dot', 'theta_dot', 'psi_dot')
NEVER = 'never'
ANGLE_STATES = frozenset({'phi', 'theta', 'psi'})
TRACKING_KEYS = ('x', 'y', 'z', 'psi')
CONTROL_NAMES = ('U1', 'U2', 'U3', 'U4')
OUTCOMES = ('completed', 'diverged', 'aborted')
MEASUREMENT = 'measurement'
UNKNOWN = '?'


def stats(values) -> dict:
    """{'mean', 'sd' (ddof=1, None when n = 1), 'min', 'max', 'n'} of a non-empty sequence."""
    values = [float(v) for v in values]
    n = len(values)
    if n == 0:
        raise ValueError('stats of no values')
    mean = math.fsum(values) / n
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else None
    return {'mean': mean, 'sd': sd, 'min': min(values), 'max': max(values), 'n': n}


def _state_stats(group: dict, states) -> dict:
    """An observer's entry of one case: its seeds, n, stats per state and of the samples."""
    entry = {'seeds': _sorted_seeds(group['seeds']), 'n': len(group['rows'])}
    for state in states:
        entry[state] = stats([row[state] for row in group['rows']])
    entry['samples'] = stats([row.get('n', 0) for row in group['rows']])
    return entry


def _case_key(case) -> str:
    return UNKNOWN if case is None else str(case)


def _sorted_cases(cases) -> list[str]:
    return sorted(set(cases), key=lambda c: (c == UNKNOWN, c not in CASES, c))


def _seed(score):
    seed = score.get('seed')
    return seed if isinstance(seed, int) and not isinstance(seed, bool) else None


def _sorted_seeds(seeds) -> list:
    return sorted(seeds, key=lambda s: (s is None, s if s is not None else 0))


def _number(value) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def summarise(scores: list[dict], problems: list[dict] | None = None) -> dict:
    """The summary of many bags' scores (see the module docstring). ``problems``: the
    entries of :func:`score_bags` (bags that could not be scored are listed, with the
    reason, under ``unscored``; warnings of scored bags come from their scores).

    Keys: ``schema`` (SUMMARY_SCHEMA_VERSION), ``kind``, ``bags`` (given), ``scored``,
    ``cases`` (A, B, C first, '?' last), ``observers`` (sorted, 'measurement' last),
    ``states``, ``window`` (the common --window or None), ``runs`` (one line per scored
    bag), ``mse[case][observer]`` = {seeds, n, x..psi: stats, samples: stats of the
    per-bag sample counts}, ``flights[case][feedback]`` = {seeds, n, outcomes,
    tracking_rmse: {seeds, x, y, z, psi: stats, xyz: stats of each flight's position
    RMSE sqrt(x^2 + y^2 + z^2)} or None, control_total_variation: {seeds,
    U1..U4: stats} or None}, ``outcomes[case]``, ``duplicate_seeds`` (a (case, seed)
    scored more than once), ``warnings`` ({bag, case, seed, problem}), ``unscored``
    ({bag, reason, scored: False}); ``mixed_windows`` when the bags used different windows;
    additive: ``mse_rates[case][observer]`` = {seeds, n, x_dot..psi_dot: stats, samples:
    stats} (as mse's, from each score's ``mse_rates``), ``convergence[case][observer]`` =
    {seeds, n, converged, never, no_threshold (counts of flights), converged_seeds, t_s:
    stats of t_s over the flights that converged or None}. Every bag counts whatever its
    outcome (the outcomes are counted beside; the module docstring says why)."""
    mse_values: dict[str, dict[str, dict]] = {}       # case -> observer -> {seeds, rows}
    flight_values: dict[str, dict[str, dict]] = {}    # case -> feedback -> {...}
    observers: list[str] = []
    warnings: list[dict] = []
    windows = set()
    seen: dict[tuple, int] = {}
    rate_values: dict[str, dict[str, dict]] = {}      # case -> observer -> {seeds, rows}
    convergence_values: dict[str, dict[str, list]] = {}   # case -> observer -> [(seed, row)]
    for score in scores:
        case = _case_key(score.get('case'))
        seed = _seed(score)
        seen[(case, seed)] = seen.get((case, seed), 0) + 1
        windows.add(tuple(score['window']) if score.get('window') else None)
        for name, row in (score.get('mse') or {}).items():
            if not all(_number(row.get(s)) for s in STATES):
                continue
            if name not in observers and name != MEASUREMENT:
                observers.append(name)
            group = mse_values.setdefault(case, {}).setdefault(name, {'seeds': [], 'rows': []})
            group['seeds'].append(seed)
            group['rows'].append(row)
        for name, row in (score.get('mse_rates') or {}).items():
            if isinstance(row, dict) and all(_number(row.get(s)) for s in RATE_STATES):
                group = rate_values.setdefault(case, {}).setdefault(
                    name, {'seeds': [], 'rows': []})
                group['seeds'].append(seed)
                group['rows'].append(row)
        for name, row in (score.get('convergence') or {}).items():
            if isinstance(row, dict) and 't_s' in row:
                convergence_values.setdefault(case, {}).setdefault(name, []).append(
                    (seed, row['t_s']))
        feedback = score.get('feedback')
        feedback = feedback if isinstance(feedback, str) else UNKNOWN
        flight = flight_values.setdefault(case, {}).setdefault(
            feedback, {'seeds': [], 'outcomes': dict.fromkeys(OUTCOMES, 0), 'tracking': [],
                       'tracking_seeds': [], 'control': [], 'control_seeds': []})
        flight['seeds'].append(seed)
        outcome = score.get('outcome')
        flight['outcomes'][outcome] = flight['outcomes'].get(outcome, 0) + 1
        tracking = score.get('tracking_rmse') or {}
        if all(_number(tracking.get(k)) for k in TRACKING_KEYS):
            flight['tracking'].append(tracking)
            flight['tracking_seeds'].append(seed)
        control = score.get('control') or {}
        if all(_number((control.get(u) or {}).get('total_variation')) for u in CONTROL_NAMES):
            flight['control'].append(control)
            flight['control_seeds'].append(seed)
        for problem in score.get('problems') or ():
            warnings.append({'bag': score.get('bag'), 'case': case, 'seed': seed,
                             'problem': problem})
    observers = sorted(observers) + ([MEASUREMENT] if any(
        MEASUREMENT in groups for groups in mse_values.values()) else [])
    cases = _sorted_cases(list(mse_values) + list(flight_values))

    mse: dict[str, dict[str, dict]] = {}
    for case in cases:
        for name in observers:
            group = mse_values.get(case, {}).get(name)
            if group is None:
                continue
            mse.setdefault(case, {})[name] = _state_stats(group, STATES)

    mse_rates: dict[str, dict[str, dict]] = {}
    for case in _sorted_cases(rate_values):
        for name in sorted(rate_values[case]):
            mse_rates.setdefault(case, {})[name] = _state_stats(rate_values[case][name],
                                                                RATE_STATES)

    convergence: dict[str, dict[str, dict]] = {}
    for case in _sorted_cases(convergence_values):
        for name in sorted(convergence_values[case]):
            pairs = convergence_values[case][name]
            times = [(seed, t) for seed, t in pairs if _number(t)]
            convergence.setdefault(case, {})[name] = {
                'seeds': _sorted_seeds([seed for seed, _ in pairs]), 'n': len(pairs),
                'converged': len(times),
                'never': sum(1 for _, t in pairs if t == NEVER),
                'no_threshold': sum(1 for _, t in pairs if t is None),
                'converged_seeds': _sorted_seeds([seed for seed, _ in times]),
                't_s': stats([t for _, t in times]) if times else None}

    flights: dict[str, dict[str, dict]] = {}
    for case in cases:
        for feedback in sorted(flight_values.get(case, {})):
            f = flight_values[case][feedback]
            entry = {'seeds': _sorted_seeds(f['seeds']), 'n': len(f['seeds']),
                     'outcomes': f['outcomes'], 'tracking_rmse': None,
                     'control_total_variation': None}
            if f['tracking']:
                entry['tracking_rmse'] = {
                    'seeds': _sorted_seeds(f['tracking_seeds']),
                    **{k: stats([t[k] for t in f['tracking']]) for k in TRACKING_KEYS},
                    'xyz': stats([math.sqrt(t['x'] ** 2 + t['y'] ** 2 + t['z'] ** 2)
                                  for t in f['tracking']])}
            if f['control']:
                entry['control_total_variation'] = {
                    'seeds': _sorted_seeds(f['control_seeds']),
                    **{u: stats([c[u]['total_variation'] for c in f['control']])
                       for u in CONTROL_NAMES}}
            flights.setdefault(case, {})[feedback] = entry

    outcomes = {case: dict.fromkeys(OUTCOMES, 0) for case in cases}
    for case, groups in flights.items():
        for entry in groups.values():
            for outcome, count in entry['outcomes'].items():
                outcomes[case][outcome] = outcomes[case].get(outcome, 0) + count
    duplicates = [{'case': case, 'seed': seed, 'bags': n}
                  for (case, seed), n in sorted(seen.items(), key=lambda kv: (
                      kv[0][0], kv[0][1] is None, kv[0][1] or 0)) if n > 1]
    unscored = [dict(p) for p in problems or () if not p.get('scored')]
    summary = {
        'schema': SUMMARY_SCHEMA_VERSION,
        'kind': 'quadsitl score summary',
        'bags': len(scores) + len(unscored),
        'scored': len(scores),
        'cases': cases,
        'observers': observers,
        'states': list(STATES),
        'window': list(next(iter(windows))) if len(windows) == 1 and None not in windows
        else None,
        'runs': [{'bag': sc.get('bag'), 'case': _case_key(sc.get('case')), 'seed': _seed(sc),
                  'feedback': sc.get('feedback'), 'outcome': sc.get('outcome'),
                  'steps': sc.get('steps'), 'problems': len(sc.get('problems') or ())}
                 for sc in scores],
        'mse': mse,
        'flights': flights,
        'outcomes': outcomes,
        'duplicate_seeds': duplicates,
        'warnings': warnings,
        'unscored': unscored,
        'mse_rates': mse_rates,
        'convergence': convergence,
    }
    if len(windows) > 1:
        summary['mixed_windows'] = sorted([list(w) if w else None for w in windows],
                                          key=lambda w: (w is not None, w or []))
    return summary


# --------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------

def _cell(stat: dict | None, fmt: str = '.3e') -> str:
    if stat is None:
        return '–'
    mean = format(stat['mean'], fmt)
    return mean if stat['sd'] is None else f"{mean} ± {format(stat['sd'], fmt)}"


def _seed_text(seeds) -> str:
    return ', '.join('?' if s is None else str(s) for s in seeds)


def format_summary_table(summary: dict) -> str:
    """Markdown, the paper's Table 4 layout: a row per state; column groups per observer
    (measurement last), within each the cases (A, B, C, ...), cells mean ± sd over seeds
    (the mean alone when n = 1, – when the observer did not run in that case)."""
    cases, observers = summary['cases'], summary['observers']
    window = summary.get('window')
    head = (f"MSE over seeds, mean ± sd (ddof=1): {summary['scored']} bags"
            + (f", window [{window[0]:g}, {window[1]:g}] s" if window else ''))
    lines = [head, '']
    if observers and cases:
        columns = [(o, c) for o in observers for c in cases]
        lines.append('| state | ' + ' | '.join(f'{o} {c}' for o, c in columns) + ' |')
        lines.append('|---|' + '---|' * len(columns))
        for state in STATES:
            unit = 'rad^2' if state in ANGLE_STATES else 'm^2'
            cells = [_cell((summary['mse'].get(c, {}).get(o) or {}).get(state))
                     for o, c in columns]
            lines.append(f'| {state} ({unit}) | ' + ' | '.join(cells) + ' |')
        lines.append('| n (seeds) | ' + ' | '.join(
            (lambda e: f"{e['n']} ({_seed_text(e['seeds'])})" if e else '0')(
                summary['mse'].get(c, {}).get(o)) for o, c in columns) + ' |')
    else:
        lines.append('(no MSE rows: no bag had both truth and estimates)')
    flights = summary['flights']
    rows = [(c, fb, e) for c in cases for fb, e in flights.get(c, {}).items()]
    if rows:
        lines += ['', 'Per flight, by case and feedback observer (mean ± sd over seeds):', '',
                  '| case | feedback | n (seeds) | outcomes | tracking RMSE x (m) | y (m) | '
                  'z (m) | psi (rad) | control TV U1 | U2 | U3 | U4 |',
                  '|---|---|---|---|---|---|---|---|---|---|---|---|']
        for case, feedback, e in rows:
            outcomes = ', '.join(f'{k} {v}' for k, v in e['outcomes'].items() if v) or '–'
            tr = e['tracking_rmse'] or {}
            tv = e['control_total_variation'] or {}
            lines.append(
                f"| {case} | {feedback} | {e['n']} ({_seed_text(e['seeds'])}) | {outcomes} | "
                + ' | '.join(_cell(tr.get(k), '.3f') for k in TRACKING_KEYS) + ' | '
                + ' | '.join(_cell(tv.get(u), '.3g') for u in CONTROL_NAMES) + ' |')
    convergence = summary.get('convergence') or {}
    rows = [(c, o, e) for c in _sorted_cases(convergence)
            for o, e in sorted(convergence[c].items())]
    if rows:
        lines += ['', 'Time to converge after the reset (the 1 s rolling RMS of every measured '
                  "state's error below the noise's sd, and staying there), mean ± sd over the "
                  'flights that converged:', '',
                  '| case | observer | n (seeds) | converged | never | t_s (s) |',
                  '|---|---|---|---|---|---|']
        for case, name, e in rows:
            never = str(e['never']) + (f", {e['no_threshold']} without threshold"
                                       if e['no_threshold'] else '')
            lines.append(f"| {case} | {name} | {e['n']} ({_seed_text(e['seeds'])}) | "
                         f"{e['converged']} | {never} | {_cell(e['t_s'], '.3f')} |")
    for d in summary.get('duplicate_seeds') or ():
        lines.append(f"note: case {d['case']} seed {d['seed']} appears in {d['bags']} bags")
    if summary.get('mixed_windows'):
        lines.append(f"note: the bags were scored over different windows: "
                     f"{summary['mixed_windows']}")
    for p in summary.get('unscored') or ():
        lines.append(f"not scored: {p.get('bag')}: {p.get('reason')}")
    if summary.get('warnings'):
        lines.append(f"warnings: {len(summary['warnings'])} (see the JSON summary)")
    return '\n'.join(lines) + '\n'


def _csv_num(value) -> str:
    return '' if value is None else repr(float(value))


def format_summary_csv(summary: dict) -> str:
    """Long format, one line per statistic:
    kind,case,observer,quantity,mean,sd,min,max,n,seeds. kind is mse (observer = the
    observer or measurement), tracking_rmse / control_total_variation / outcome (observer =
    the feedback observer; for outcome, quantity is the outcome and n its count). sd is
    empty when n = 1; seeds are space-separated."""
    lines = ['kind,case,observer,quantity,mean,sd,min,max,n,seeds']

    def add(kind, case, observer, quantity, stat, seeds):
        lines.append(','.join([kind, case, observer, quantity, _csv_num(stat['mean']),
                               _csv_num(stat['sd']), _csv_num(stat['min']),
                               _csv_num(stat['max']), str(stat['n']),
                               ' '.join('?' if s is None else str(s) for s in seeds)]))

    for case in summary['cases']:
        for observer in summary['observers']:
            entry = summary['mse'].get(case, {}).get(observer)
            if entry:
                for state in STATES:
                    add('mse', case, observer, state, entry[state], entry['seeds'])
    for case in summary['cases']:
        for feedback, e in summary['flights'].get(case, {}).items():
            if e['tracking_rmse']:
                for k in TRACKING_KEYS:
                    add('tracking_rmse', case, feedback, k, e['tracking_rmse'][k],
                        e['tracking_rmse']['seeds'])
            if e['control_total_variation']:
                for u in CONTROL_NAMES:
                    add('control_total_variation', case, feedback, u,
                        e['control_total_variation'][u], e['control_total_variation']['seeds'])
            for outcome, count in e['outcomes'].items():
                lines.append(f"outcome,{case},{feedback},{outcome},,,,,{count},"
                             + ' '.join('?' if s is None else str(s) for s in e['seeds']))
    return '\n'.join(lines) + '\n'


# --------------------------------------------------------------------------------------
# Scoring many bags
# --------------------------------------------------------------------------------------

def score_bags(paths, window=None) -> tuple[list[dict], list[dict]]:
    """Scores every bag; never raises for one bad bag.

    Returns ``(scores, problems)``: ``scores`` in the order given (each with ``'bag'``: the
    path as given), ``problems`` a list of ``{'bag', 'reason', 'scored'}``: ``scored``
    False for a bag that could not be scored at all (the reason says why), True for each
    warning of a bag that was scored (its ``score['problems']``, e.g. a truncated bag).
    """
    from .flightdata import ScoreError
    from .score import score_bag
    scores, problems = [], []
    for path in paths:
        bag = str(path)
        try:
            score = score_bag(Path(path), window)
        except ScoreError as exc:
            problems.append({'bag': bag, 'reason': str(exc), 'scored': False})
            continue
        except Exception as exc:  # noqa: BLE001 - one bag must not stop the others
            problems.append({'bag': bag, 'reason': f'internal error while scoring '
                             f'({type(exc).__name__}: {exc})', 'scored': False})
            continue
        score['bag'] = bag
        scores.append(score)
        for problem in score.get('problems') or ():
            problems.append({'bag': bag, 'reason': problem, 'scored': True})
    return scores, problems


def format_problem(problem: dict) -> str:
    """One line for stderr: 'BAG: not scored: REASON' or 'BAG: warning: REASON'."""
    kind = 'warning' if problem.get('scored') else 'not scored'
    return f"{problem['bag']}: {kind}: {problem['reason']}"
