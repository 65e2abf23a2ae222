"""Paired statistics for comparing state observers over seeds (docs/statistics.md).

Every observer of a flight sees the same measurements, so the same noise and gust draws,
and flights of the same (case, seed) draw the same noise and gusts whatever observer feeds
the controller. Comparing two observers flight by flight (a paired comparison) removes
that shared variation from the comparison; comparing their means over seeds does not.

Plain functions, ROS-free (numpy, scipy.stats), on plain numbers or on the score dicts of
:func:`quad_bringup.evaluate.score.score_flight`:

- :func:`paired_stats`: two equal-length sequences -> the differences' mean with its
  95 % Student-t interval (as a ratio too when the differences are of logs), wins, ties,
  the Wilcoxon signed-rank p-value;
- :func:`holm`: Holm-Bonferroni step-down adjusted p-values;
- :func:`compare_values`: two mappings key -> value, paired over their common keys;
- :func:`compare_scores`: scores of many flights, pairs of observers -> one row per pair,
  case and state, Holm across every row of the call (:func:`with_holm`);
- :func:`comparison_result`: that result's layout around rows made by hand;
- :func:`format_compare_table`, :func:`format_compare_csv`.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Hashable, Mapping, Sequence

import numpy as np
from scipy import stats as sps

from .summary import STATES, TRACKING_KEYS, UNKNOWN

ALPHA = 0.05
CONFIDENCE = 0.95
#: scipy.stats.wilcoxon's treatment of zero differences: dropped (Wilcoxon's own rule).
WILCOXON_ZERO_METHOD = 'wilcox'
#: scipy's 'auto': exact for n <= 50 without ties or zeros; with them, an exhaustive
#: sign-flip permutation for n <= 13, else the normal approximation (docs/statistics.md).
WILCOXON_METHOD = 'auto'
#: What compare_scores compares, and over which quantities ("states"):
#: 'mse': two observers within each flight (score['mse'][name][state]);
#: 'tracking_rmse': the flights of two feedback observers (score['feedback']), paired by
#: the key (default (case, seed)), score['tracking_rmse'][quantity].
METRICS = {'mse': STATES, 'tracking_rmse': TRACKING_KEYS}
RESULT_KIND = 'quadsitl paired comparison'


# --------------------------------------------------------------------------------------
# Two samples
# --------------------------------------------------------------------------------------

def paired_differences(a: Sequence[float], b: Sequence[float], log: bool = True) -> np.ndarray:
    """d_i = log(a_i) - log(b_i) (natural log) when ``log``, else a_i - b_i.

    ValueError: lengths differ, no pairs, a value not finite, or (log) not positive."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape:
        raise ValueError(f'paired samples need two 1-D sequences of one length, '
                         f'got {a.shape} and {b.shape}')
    if len(a) == 0:
        raise ValueError('paired samples: no pairs')
    for name, values in (('a', a), ('b', b)):
        bad = ~np.isfinite(values) | ((values <= 0) if log else False)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            need = 'finite and positive (log differences)' if log else 'finite'
            raise ValueError(f'paired samples: {name}[{i}] = {float(values[i])!r}; values '
                             f'must be {need}')
    return np.log(a) - np.log(b) if log else a - b


def mean_interval(d: np.ndarray, confidence: float = CONFIDENCE) -> tuple | None:
    """The Student-t interval (n - 1 degrees of freedom) of the mean of ``d``; None for
    n < 2."""
    n = len(d)
    if n < 2:
        return None
    mean = float(np.mean(d))
    t = float(sps.t.ppf(0.5 + confidence / 2, n - 1))
    half = t * float(np.std(d, ddof=1)) / math.sqrt(n)
    return mean - half, mean + half


def wilcoxon_p(d: np.ndarray) -> float | None:
    """The two-sided Wilcoxon signed-rank p-value of the differences ``d`` (zeros dropped,
    WILCOXON_ZERO_METHOD; WILCOXON_METHOD); None for n < 2 or every difference zero."""
    if len(d) < 2 or not np.any(d != 0):
        return None
    result = sps.wilcoxon(d, zero_method=WILCOXON_ZERO_METHOD, alternative='two-sided',
                          method=WILCOXON_METHOD)
    return float(result.pvalue)


def paired_stats(a: Sequence[float], b: Sequence[float], log: bool = True) -> dict:
    """Paired statistics of a against b (docs/statistics.md "Method").

    Keys: ``n``; ``log``; ``mean_diff`` (mean of d = log a - log b, or a - b), ``sd_diff``
    (ddof = 1, None for n < 2); ``ci_low``, ``ci_high`` (95 % Student-t interval of the
    mean, None for n < 2); ``ratio`` = exp(mean_diff) (the geometric mean of a/b) and
    ``ratio_ci`` = [exp(ci_low), exp(ci_high)] when ``log``, else None; ``wins_a`` (a < b:
    lower is better), ``wins_b``, ``ties``; ``p_wilcoxon`` (two-sided, None for n < 2 or
    every difference zero). ValueError for input :func:`paired_differences` refuses."""
    d = paired_differences(a, b, log)
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = len(d)
    mean = float(np.mean(d))
    interval = mean_interval(d)
    ci_low, ci_high = interval if interval else (None, None)
    return {
        'n': n,
        'log': bool(log),
        'mean_diff': mean,
        'sd_diff': float(np.std(d, ddof=1)) if n > 1 else None,
        'ci_low': ci_low,
        'ci_high': ci_high,
        'ratio': math.exp(mean) if log else None,
        'ratio_ci': [math.exp(ci_low), math.exp(ci_high)] if log and interval else None,
        'wins_a': int(np.sum(a < b)),
        'wins_b': int(np.sum(a > b)),
        'ties': int(np.sum(a == b)),
        'p_wilcoxon': wilcoxon_p(d),
    }


# --------------------------------------------------------------------------------------
# Many comparisons
# --------------------------------------------------------------------------------------

def holm(p_values: Sequence[float | None]) -> list[float | None]:
    """Holm-Bonferroni step-down adjusted p-values, in the order given: the i-th smallest
    of the m p-values (i = 1..m) becomes max over j <= i of min(1, (m - j + 1) p_(j)).
    None entries stay None and do not count in m (docs/statistics.md "Method")."""
    present = [(p, i) for i, p in enumerate(p_values) if p is not None]
    for p, i in present:
        if not (0.0 <= p <= 1.0):
            raise ValueError(f'holm: p-value {i} is {p!r}, not in [0, 1]')
    m = len(present)
    adjusted: list[float | None] = [None] * len(p_values)
    running = 0.0
    for rank, (p, i) in enumerate(sorted(present)):
        running = max(running, min(1.0, (m - rank) * p))
        adjusted[i] = running
    return adjusted


def with_holm(rows: list[dict], alpha: float = ALPHA) -> list[dict]:
    """Copies of ``rows`` (each with ``p_wilcoxon``) with ``p_holm`` (Holm across all the
    rows given) and ``significant`` (p_holm <= alpha; False when p_holm is None)."""
    adjusted = holm([row['p_wilcoxon'] for row in rows])
    return [dict(row, p_holm=p, significant=p is not None and p <= alpha)
            for row, p in zip(rows, adjusted)]


def _number(value) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def _sort_key(key):
    """Orders keys of mixed types (None last) deterministically."""
    if isinstance(key, tuple):
        return tuple(_sort_key(k) for k in key)
    return (key is None, str(type(key).__name__), key if key is not None else 0)


def _jsonable(key):
    return [_jsonable(k) for k in key] if isinstance(key, tuple) else key


def compare_values(values_a: Mapping[Hashable, float], values_b: Mapping[Hashable, float],
                   log: bool = True) -> dict:
    """:func:`paired_stats` of two mappings key -> value over their common keys (in sorted
    key order), with ``keys`` (those paired, JSON-able: tuples as lists), ``only_a`` and
    ``only_b`` (the keys left out). The lower-level half of :func:`compare_scores`, for
    pairs it does not make (docs/statistics.md "From Python"). ValueError when no key
    is common."""
    common = sorted(set(values_a) & set(values_b), key=_sort_key)
    if not common:
        raise ValueError('compare_values: no key in common')
    for side, values in (('a', values_a), ('b', values_b)):
        for k in common:
            if not _number(values[k]) or (log and values[k] <= 0):
                need = 'finite and positive (log differences)' if log else 'finite'
                raise ValueError(f'{side} at {_jsonable(k)!r} is {values[k]!r}; values must '
                                 f'be {need}')
    result = paired_stats([values_a[k] for k in common], [values_b[k] for k in common], log)
    result['keys'] = [_jsonable(k) for k in common]
    result['only_a'] = [_jsonable(k) for k in sorted(set(values_a) - set(values_b),
                                                      key=_sort_key)]
    result['only_b'] = [_jsonable(k) for k in sorted(set(values_b) - set(values_a),
                                                      key=_sort_key)]
    return result


# --------------------------------------------------------------------------------------
# Scores of flights
# --------------------------------------------------------------------------------------

def flight_key(score: dict) -> tuple:
    """The default pairing key of a flight: (case, seed)."""
    return (_case(score), score.get('seed'))


def _case(score: dict) -> str:
    case = score.get('case')
    return UNKNOWN if case is None else str(case)


def _usable(row, quantities) -> bool:
    """A row counts when every quantity is a finite number (summary.summarise's rule)."""
    return isinstance(row, Mapping) and all(_number(row.get(q)) for q in quantities)


def _rows_of(score: dict, metric: str) -> dict:
    """{name: row} a flight contributes: every observer's MSE row ('mse'), or its feedback
    observer's tracking RMSE ('tracking_rmse')."""
    if metric == 'mse':
        return dict(score.get('mse') or {})
    feedback = score.get('feedback')
    return {feedback: score.get('tracking_rmse')} if isinstance(feedback, str) else {}


def _duplicate_message(first: dict, second: dict, case, k, owner, default_key) -> str:
    which = f"seed {second.get('seed')}" if default_key else f'key {_jsonable(k)!r}'
    flown = f' with {owner} feeding the controller' if owner else ''
    return (f"two flights of case {case} {which}{flown}: {first.get('bag', '?')} and "
            f"{second.get('bag', '?')}; each is paired once")


def _flight_table(scores, metric, key) -> tuple[dict, dict]:
    """``(values, flights)``: values[name][case][(key)] = row (usable rows only);
    flights[(case, key, owner)] = the score, owner None for 'mse' (one flight per key),
    the feedback observer for 'tracking_rmse'. ValueError for a key twice."""
    quantities = METRICS[metric]
    values: dict[str, dict[str, dict]] = {}
    flights: dict[tuple, dict] = {}
    for score in scores:
        case, k = _case(score), key(score)
        rows = _rows_of(score, metric)
        owner = None if metric == 'mse' else next(iter(rows), None)
        if metric != 'mse' and owner is None:
            continue                        # no feedback observer: in no pair of feedbacks
        if (case, k, owner) in flights:
            raise ValueError(_duplicate_message(flights[(case, k, owner)], score, case, k,
                                                owner, key is flight_key))
        flights[(case, k, owner)] = score
        for name, row in rows.items():
            if _usable(row, quantities):
                values.setdefault(name, {}).setdefault(case, {})[k] = row
    return values, flights


def _left_out(flights, values, a, b, metric) -> dict:
    """The flights of the pair that lack one of the two (or, for 'mse', both)."""
    out = []
    for (case, k, owner), score in flights.items():
        if metric != 'mse' and owner not in (a, b):
            continue                                # another observer's flight
        missing = [name for name in (a, b) if k not in values.get(name, {}).get(case, {})]
        if missing:
            out.append({'case': case, 'seed': score.get('seed'), 'key': _jsonable(k),
                        'bag': score.get('bag'), 'missing': missing})
    return {'a': a, 'b': b, 'count': len(out), 'flights': out}


def _pair_rows(values, a, b, metric, log) -> list[dict]:
    """The rows of one pair: per case (A, B, C, ..., '?' last) and quantity, where the
    two have at least one flight in common."""
    rows = []
    cases_a, cases_b = values.get(a, {}), values.get(b, {})
    for case in sorted(set(cases_a) & set(cases_b), key=lambda c: (c == UNKNOWN, c)):
        if not set(cases_a[case]) & set(cases_b[case]):
            continue
        for quantity in METRICS[metric]:
            try:
                stats = compare_values({k: row[quantity] for k, row in cases_a[case].items()},
                                       {k: row[quantity] for k, row in cases_b[case].items()},
                                       log)
            except ValueError as exc:
                raise ValueError(f'{a} vs {b}, case {case}, {quantity}: {exc}') from None
            del stats['only_a'], stats['only_b']          # reported once, in left_out
            rows.append({'case': case, 'state': quantity, 'a': a, 'b': b, **stats})
    return rows


def compare_scores(scores: list[dict], pairs: Sequence[tuple[str, str]], metric: str = 'mse',
                   key: Callable[[dict], Hashable] | None = None, log: bool = True,
                   alpha: float = ALPHA) -> dict:
    """Paired comparisons of flights' scores (docs/statistics.md).

    ``metric`` 'mse': for each pair (a, b) of observer names, the flights holding both
    (score['mse'][a] and [b], every state finite) are paired with themselves, per case,
    and each of the six STATES compared. 'tracking_rmse': a and b are feedback observers;
    a flight of a is paired with the flight of b of the same case and key, and the
    tracking RMSE x, y, z, psi compared. ``key(score)``: the pairing key within a case,
    default (case, seed) (:func:`flight_key`); two flights of one case and key (for
    'tracking_rmse': of one feedback observer) are a ValueError. Holm across every row of
    the call (all pairs x cases x states).

    Returns (JSON-able) ``{'kind', 'metric', 'log', 'alpha', 'confidence', 'paired_by',
    'pairs', 'holm_m', 'comparisons', 'left_out'}``: ``comparisons`` one row per pair, case
    and state, :func:`paired_stats` keys plus ``case``, ``state``, ``a``, ``b``, ``keys``
    (the paired keys), ``p_holm``, ``significant``; ``left_out`` per pair ``{'a', 'b',
    'count', 'flights': [{'case', 'seed', 'key', 'bag', 'missing'}]}``: the flights where
    one of the two is missing or not finite (for 'mse' a flight missing both is listed
    too)."""
    if metric not in METRICS:
        raise ValueError(f'metric {metric!r}: one of {", ".join(METRICS)}')
    pairs = [tuple(pair) for pair in pairs]
    for pair in pairs:
        if len(pair) != 2 or pair[0] == pair[1]:
            raise ValueError(f'a pair is two different names, got {pair!r}')
    values, flights = _flight_table(scores, metric, key or flight_key)
    rows = [row for a, b in pairs for row in _pair_rows(values, a, b, metric, log)]
    return comparison_result(
        rows, metric=metric, log=log, alpha=alpha, pairs=pairs,
        left_out=[_left_out(flights, values, a, b, metric) for a, b in pairs],
        paired_by='case, seed' if key is None else 'case, key')


def comparison_result(rows: list[dict], *, metric: str, log: bool, alpha: float = ALPHA,
                      pairs: Sequence[tuple[str, str]] = (), left_out: Sequence[dict] = (),
                      paired_by: str = 'case, seed') -> dict:
    """The result layout of :func:`compare_scores` around rows made elsewhere (each with
    ``case``, ``state``, ``a``, ``b`` and the :func:`paired_stats` keys, e.g. from
    :func:`compare_values`): Holm across all of them (:func:`with_holm`), ready for
    :func:`format_compare_table` and :func:`format_compare_csv`."""
    rows = with_holm(rows, alpha)
    return {
        'kind': RESULT_KIND,
        'metric': metric,
        'log': bool(log),
        'alpha': alpha,
        'confidence': CONFIDENCE,
        'paired_by': paired_by,
        'pairs': [list(pair) for pair in pairs],
        'holm_m': sum(row['p_wilcoxon'] is not None for row in rows),
        'comparisons': rows,
        'left_out': list(left_out),
    }


# --------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------

def _num(value, fmt: str) -> str:
    return '–' if value is None else format(value, fmt)


def _difference_label(result: dict) -> str:
    metric = {'mse': 'MSE', 'tracking_rmse': 'tracking RMSE'}.get(result['metric'],
                                                                 result['metric'])
    return f'Δlog {metric}' if result['log'] else f'Δ {metric}'


def _difference_cell(row: dict, log: bool) -> str:
    fmt = '+.3f' if log else '+.3e'
    interval = ('' if row['ci_low'] is None else
                f" [{format(row['ci_low'], fmt)}, {format(row['ci_high'], fmt)}]")
    return format(row['mean_diff'], fmt) + interval


def _ratio_cell(row: dict) -> str:
    if row['ratio'] is None:
        return '–'
    interval = row['ratio_ci']
    return _num(row['ratio'], '.3g') + (
        f' [{interval[0]:.3g}, {interval[1]:.3g}]' if interval else '')


def _wins_cell(row: dict) -> str:
    ties = f", {row['ties']} tied" if row['ties'] else ''
    return f"{row['wins_a']}–{row['wins_b']} of {row['n']}{ties}"


def format_compare_table(result: dict) -> str:
    """Markdown, one block per case: state | A vs B | mean Δlog MSE [95 % CI] | ratio
    [95 % CI] | wins (a–b of n) | p (Wilcoxon) | p Holm (* at or below alpha)."""
    label = _difference_label(result)
    rows = result['comparisons']
    cases = list(dict.fromkeys(row['case'] for row in rows))
    cases.sort(key=lambda c: (c == UNKNOWN, c))
    what = ("Δ = a − b of natural logs (negative: a lower); ratio = exp(mean Δ), the "
            "geometric mean of a/b" if result['log'] else 'Δ = a − b (negative: a lower)')
    lines = [f"Paired over flights ({result['paired_by']}): {what}.",
             f"{int(round(result['confidence'] * 100))} % Student-t intervals; Wilcoxon "
             f"signed-rank p (two-sided), Holm over the {result['holm_m']} p-values of this "
             f"comparison; * p Holm <= {result['alpha']:g}.", '']
    for case in cases:
        lines += [f'### Case {case}', '',
                  f'| state | A vs B | mean {label} [95 % CI] | ratio [95 % CI] | wins | p | '
                  'p Holm |', '|---|---|---|---|---|---|---|']
        for row in (r for r in rows if r['case'] == case):
            star = ' *' if row['significant'] else ''
            lines.append(f"| {row['state']} | {row['a']} vs {row['b']} | "
                         f"{_difference_cell(row, result['log'])} | {_ratio_cell(row)} | "
                         f"{_wins_cell(row)} | {_num(row['p_wilcoxon'], '.3g')} | "
                         f"{_num(row['p_holm'], '.3g')}{star} |")
        lines.append('')
    if not rows:
        lines += ['(no comparison: no flight holds both of a pair)', '']
    for entry in result['left_out']:
        if entry['count']:
            lines.append(f"left out of {entry['a']} vs {entry['b']}: {entry['count']} "
                         'flight(s) without both: ' + '; '.join(
                             f"case {f['case']} seed {f['seed']} "
                             f"(no {', '.join(f['missing'])})"
                             for f in entry['flights']))
    return '\n'.join(lines).rstrip('\n') + '\n'


CSV_COLUMNS = ('metric', 'log', 'case', 'state', 'a', 'b', 'n', 'mean_diff', 'sd_diff',
               'ci_low', 'ci_high', 'ratio', 'ratio_ci_low', 'ratio_ci_high', 'wins_a',
               'wins_b', 'ties', 'p_wilcoxon', 'p_holm', 'significant')


def _csv_cell(value) -> str:
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def format_compare_csv(result: dict) -> str:
    """One line per comparison, the columns CSV_COLUMNS (empty for None; floats as repr,
    so they read back exactly)."""
    lines = [','.join(CSV_COLUMNS)]
    for row in result['comparisons']:
        ratio_ci = row['ratio_ci'] or (None, None)
        cells = dict(row, metric=result['metric'], log=result['log'],
                     ratio_ci_low=ratio_ci[0], ratio_ci_high=ratio_ci[1])
        lines.append(','.join(_csv_cell(cells[c]) for c in CSV_COLUMNS))
    return '\n'.join(lines) + '\n'
