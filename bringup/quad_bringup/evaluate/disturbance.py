"""`quad study --tuned FILE... --wind-gains G,G,...`: the disturbance sweep (issue 24): Table 4
of the tuned observers at each gust strength `plant.wind.gain` (k_w, 1/s; default 0.3), to
find the gain at which our MSE magnitudes meet the paper's and whether the paper's ordering
(MLNN < SHLNN < SMO) holds there.

    ros2_ws/run quad study --tuned tuned/smo.yaml ... --wind-gains 1,0.3,0.1,0.03,0
        [--seeds 101-120] [--duration 100] [--out study] [--workers 2 | --scheduler ADDRESS]

Per gain G, case A, B, C and seed: one open-loop flight, exactly tuned_study's (the default
EKF feeds the controller; every built-in observer at its default and each tuned one as a
second instance `<name>_tuned`, so both settings see the very same flight), with
`plant.wind.gain=G` set in addition. Flights of one (case, seed) at different gains draw the
same noise and gust sequences (the gain only scales the gust's acceleration), so the gains
differ by the disturbance alone. Each gain is a group of its own (`group_name`), hence its
own run folders `OUT/flights/<group>-<case>-<seed>/`.

As in the tuned study, a neural overlay that moves what its weights depend on and names no
weights file gets weights trained at its setting first (tuned_study.retrain_where_moved,
OUT/weights/). Writes OUT/disturbance.json (the flights' scores with their jobs, the
summary per gain, the paired comparisons per gain, the ordering, the implied gains, wall
time and flight count); disturbance_report writes OUT/disturbance.md and OUT/disturbance.png
and is the command line's entry (`run_cli`).

Statistics:
- per gain, summary.summarise of the gain's flights;
- per gain, the paper's ordering pair by pair at the tuned settings (tuned_study.ORDER_PAIRS
  through tuned_study.setting), paired.compare_scores: one Holm family per gain;
- `implied_gain`: per observer of the paper's Table 4 (at its tuned setting and at its
  default), case and state, the gain at which our mean MSE equals the paper's.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

from quad_plant.params import CASES

from ..config import ConfigError
from .paired import compare_scores
from .summary import STATES, summarise
from .tuned_study import (OPEN_LOOP, ORDER_PAIRS, load_tuned, observers_of, retrain_where_moved,
                          setting, tuned_instances)

#: The sweep the issue asks for (1/s): the notes' k_w = 1, our default 0.3, weaker gusts, none.
DEFAULT_GAINS = (1.0, 0.3, 0.1, 0.03, 0.0)
#: The paper's claimed ordering of the three observers its Table 4 has.
PAPER_ORDER = ('mlnn', 'shlnn', 'smo')

BRACKETED = 'bracketed'
BELOW_FLOOR = 'below the noise-only floor'
BELOW_WEAKEST = 'below the weakest gust swept'
ABOVE_LARGEST = 'above the strongest gust swept'
BETWEEN_ZERO = 'between gain 0 and the smallest positive gain swept'


# --------------------------------------------------------------------------------------
# Gains
# --------------------------------------------------------------------------------------

def parse_gains(text) -> list[float]:
    """`--wind-gains`: comma-separated gust gains k_w (1/s), each a finite number >= 0, in
    the order given, e.g. '1,0.3,0' -> [1.0, 0.3, 0.0]; ConfigError (saying what is wrong)
    for an empty list or item, something not a number, a negative or non-finite value, or a
    gain given twice."""
    text = '' if text is None else str(text)
    if not text.strip():
        raise ConfigError('--wind-gains: no gains given (e.g. --wind-gains 1,0.3,0.1,0.03,0)')
    gains = []
    for part in text.split(','):
        part = part.strip()
        if not part:
            raise ConfigError(f'--wind-gains: an empty item in {text!r} (e.g. 1,0.3,0)')
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(f'--wind-gains: {part!r} in {text!r} is not a number') from None
        if not math.isfinite(value) or value < 0:
            raise ConfigError(f'--wind-gains: {part!r} in {text!r}: a gain is a finite number '
                              '>= 0 (1/s)')
        if value in gains:
            raise ConfigError(f'--wind-gains: {part!r} given twice in {text!r}')
        gains.append(value)
    return gains


def gain_text(gain: float) -> str:
    """The shortest text that reads back as `gain` exactly: 0.3 -> '0.3', 1.0 -> '1',
    1e-05 -> '0.00001' (positional, so YAML reads it as a number)."""
    import numpy as np
    return np.format_float_positional(float(gain), trim='-')


def group_name(gain: float) -> str:
    """The group of the open-loop flights at `gain`; distinct gains give distinct groups and
    run folders (study.run_folder_name)."""
    return f'{OPEN_LOOP}, wind gain {gain_text(gain)}'


# --------------------------------------------------------------------------------------
# Flights
# --------------------------------------------------------------------------------------

def jobs(tuned: dict, gains, seeds, duration_s, cases=CASES) -> list[dict]:
    """One open-loop flight per gain x case x seed (module docstring), study.flight_config
    jobs with `wind_gain`."""
    from .tuned_study import BUILTIN
    names = observers_of(tuned)
    user = [f'run.observer_classes.{n}={tuned[n]["class"]}' for n in names if n not in BUILTIN]
    out = []
    for gain in gains:
        for case in cases:
            instances = tuned_instances(tuned, case)
            for seed in seeds:
                out.append(dict(case=case, seed=seed, duration_s=duration_s,
                                group=group_name(gain), wind_gain=float(gain),
                                instances=instances,
                                sets=user + [f'run.observers=[{",".join(names)}]',
                                             'controller.feedback=ekf',
                                             f'plant.wind.gain={gain_text(gain)}']))
    return out


# --------------------------------------------------------------------------------------
# The gain the paper's numbers imply
# --------------------------------------------------------------------------------------

def implied_gain(curve: dict, paper: float) -> dict:
    """The gust gain at which our mean MSE equals the paper's value `paper`.

    `curve`: {gain (>= 0): our mean MSE at that gain (> 0)}. The swept points, in order of
    gain, are joined segment by segment; a segment between two positive gains g_i < g_j is
    a straight line of ln(MSE) against ln(gain), so where it holds `paper`
        ln g = ln g_i + (ln paper - ln m_i) / (ln m_j - ln m_i) * (ln g_j - ln g_i)
    (g_i itself when m_i = m_j = paper). The segment from gain 0 to the smallest positive
    gain has no log-log line (ln 0 is -inf): a value it holds is reported as lying between
    gain 0 and that gain, with no number.

    Returns {'status', 'gain', 'crossings', 'monotone', 'text'}. 'crossings': every segment
    that holds `paper` ({'low', 'high', 'gain'}: the segment's gains and the interpolated
    gain, None on the segment from 0), in order of gain, so a curve that is not monotone in
    the gain (`monotone` False) can cross it more than once. 'status':
    - BRACKETED: a segment between positive gains holds it; 'gain' is the lowest such
      crossing's gain;
    - BETWEEN_ZERO: only the segment from gain 0 holds it; 'gain' None;
    - BELOW_FLOOR: no segment holds it and it is below our MSE at gain 0 (hence below every
      swept value: the noise-only floor is not reached by any gust);
    - BELOW_WEAKEST: as BELOW_FLOOR when gain 0 was not swept;
    - ABOVE_LARGEST: no segment holds it and it is above our MSE at the largest gain (hence
      above every swept value).
    For a curve that rises with the gain these are the plain cases: below the value at 0,
    between 0 and the smallest gain, bracketed by two positive gains, above the largest.
    ValueError: no gain, a negative gain, an MSE that is not a finite positive number, or a
    paper value that is not one."""
    points = sorted((float(g), float(m)) for g, m in curve.items())
    if not points:
        raise ValueError('implied_gain: no swept gain')
    for g, m in points:
        if not (math.isfinite(g) and g >= 0):
            raise ValueError(f'implied_gain: gain {g!r} is not a finite number >= 0')
        if not (math.isfinite(m) and m > 0):
            raise ValueError(f'implied_gain: MSE {m!r} at gain {g!r} is not finite and positive')
    if not (math.isfinite(paper) and paper > 0):
        raise ValueError(f'implied_gain: the paper value {paper!r} is not finite and positive')
    crossings = []
    if len(points) == 1 and points[0][1] == paper:
        crossings.append({'low': points[0][0], 'high': points[0][0], 'gain': points[0][0]})
    for (g_i, m_i), (g_j, m_j) in zip(points, points[1:]):
        if not min(m_i, m_j) <= paper <= max(m_i, m_j):
            continue
        if g_i == 0:
            gain = 0.0 if m_i == paper else None
        elif m_i == m_j:
            gain = g_i
        else:
            t = (math.log(paper) - math.log(m_i)) / (math.log(m_j) - math.log(m_i))
            gain = math.exp(math.log(g_i) + t * (math.log(g_j) - math.log(g_i)))
        if crossings and gain is not None and crossings[-1]['gain'] == gain:
            continue                       # the shared end of two segments, once
        crossings.append({'low': g_i, 'high': g_j, 'gain': gain})
    values = [m for _, m in points]
    monotone = (all(a <= b for a, b in zip(values, values[1:]))
                or all(a >= b for a, b in zip(values, values[1:])))
    located = [c for c in crossings if c['gain'] is not None]
    if located:
        status, gain = BRACKETED, located[0]['gain']
        text = f'{gain:.3g}' + (' (also ' + ', '.join(
            f"{c['gain']:.3g}" if c['gain'] is not None
            else f"0–{gain_text(c['high'])}" for c in crossings if c is not located[0])
            + ')' if len(crossings) > 1 else '')
    elif crossings:
        status, gain = BETWEEN_ZERO, None
        text = f"0–{gain_text(crossings[0]['high'])}"
    elif paper < min(values):
        status, gain = (BELOW_FLOOR if points[0][0] == 0 else BELOW_WEAKEST), None
        text = ('< floor' if status == BELOW_FLOOR else f'< {gain_text(points[0][0])}')
    else:
        status, gain = ABOVE_LARGEST, None
        text = f'> {gain_text(points[-1][0])}'
    return {'status': status, 'gain': gain, 'crossings': crossings, 'monotone': monotone,
            'text': text}


def mean_curve(summaries: dict, gains, case: str, name: str, state: str) -> dict:
    """{gain: mean MSE of `name` in `case` on `state`} over the gains whose summary has it."""
    curve = {}
    for gain in gains:
        row = (summaries.get(group_name(gain), {}).get('mse', {}).get(case, {})
               .get(name) or {}).get(state)
        if row is not None:
            curve[gain] = row['mean']
    return curve


def paper_settings(tuned: dict) -> list[tuple[str, str]]:
    """[(paper observer, our name)]: each observer of the paper's Table 4 at its tuned
    setting (if tuned) and at its default."""
    out = []
    for paper_name in PAPER_ORDER:
        for ours in dict.fromkeys([setting(paper_name, tuned), paper_name]):
            out.append((paper_name, ours))
    return out


def implied_gains(summaries: dict, gains, tuned: dict, cases) -> list[dict]:
    """One `implied_gain` row per observer setting of `paper_settings`, case and state:
    {'observer' (ours), 'paper_observer', 'case', 'state', 'paper', 'curve', **result}."""
    from .study import PAPER_TABLE_4
    rows = []
    for paper_name, ours in paper_settings(tuned):
        for case in cases:
            paper_row = PAPER_TABLE_4[paper_name].get(case)
            if paper_row is None:
                continue
            for j, state in enumerate(STATES):
                curve = mean_curve(summaries, gains, case, ours, state)
                if not curve:
                    continue
                result = implied_gain(curve, paper_row[j])
                rows.append({'observer': ours, 'paper_observer': paper_name, 'case': case,
                             'state': state, 'paper': paper_row[j],
                             'curve': [[g, m] for g, m in sorted(curve.items())], **result})
    return rows


def ordering(summaries: dict, comparisons: dict, gains, tuned: dict, cases) -> list[dict]:
    """Per gain, case and state: whether the paper's MLNN < SHLNN < SMO holds at the tuned
    settings in the mean MSEs ('in_means'), and with both steps (mlnn vs shlnn, shlnn vs
    smo) significantly lower in the gain's Holm family ('significant'); 'order': our
    ranking of the three, lowest first."""
    names = [setting(n, tuned) for n in PAPER_ORDER]
    rows = []
    for gain in gains:
        summary = summaries.get(group_name(gain), {})
        found = {(r['a'], r['b'], r['case'], r['state']): r
                 for r in (comparisons.get(gain_text(gain)) or {}).get('comparisons', [])}
        for case in cases:
            mse = summary.get('mse', {}).get(case, {})
            for state in STATES:
                means = [(mse.get(n) or {}).get(state) for n in names]
                if any(m is None for m in means):
                    continue
                means = [m['mean'] for m in means]
                steps = [found.get((a, b, case, state)) for a, b in zip(names, names[1:])]
                rows.append({
                    'gain': gain, 'case': case, 'state': state,
                    'means': dict(zip(names, means)),
                    'order': [n for _, n in sorted(zip(means, names))],
                    'in_means': means[0] < means[1] < means[2],
                    'significant': all(s is not None and s['significant'] and s['mean_diff'] < 0
                                       for s in steps)})
    return rows


# --------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------

def _note(file) -> str | None:
    """The first comment line of a `quad tune` overlay (what trial, which objective)."""
    try:
        for line in Path(file).read_text().splitlines():
            if line.startswith('#'):
                return line.lstrip('#').strip()
            if line.strip():
                return None
    except OSError:
        return None
    return None


def run_disturbance(files, gains, seeds, duration_s, out, workers: int, scheduler=None,
                    show_progress: bool = True, cases=CASES, command: str | None = None) -> dict:
    """Flies the sweep (`jobs`) on the sweep's engine (bagless), writes OUT/flights/<name>/
    and OUT/disturbance.json; returns its content (the report: disturbance_report)."""
    from .study import fly_jobs
    started = time.perf_counter()
    gains = [float(g) for g in gains]
    if not gains:
        raise ConfigError('--wind-gains: no gains given')
    tuned = load_tuned(files)
    if not tuned:
        raise ConfigError('--wind-gains needs --tuned with at least one quad tune overlay')
    for entry in tuned.values():
        for item in entry['cases'].values():
            item['note'] = _note(item['file'])
    out = Path(out)
    # as the tuned study: a neural overlay that moves what its weights depend on gets weights
    # trained at its setting first (OUT/weights/)
    retrained = retrain_where_moved(tuned, out / 'weights')
    cases = ''.join(cases)
    sweep, scores, _ = fly_jobs(jobs(tuned, gains, seeds, duration_s, cases), out, scheduler,
                                workers, show_progress, 'quad study --wind-gains')
    names = observers_of(tuned)
    pairs = [(setting(a, tuned), setting(b, tuned)) for a, b in ORDER_PAIRS
             if a in names and b in names]
    summaries, comparisons = {}, {}
    for gain in gains:
        mine = [s for s in scores if s['job']['wind_gain'] == gain]
        if not mine:
            continue
        summaries[group_name(gain)] = summarise(mine)
        comparisons[gain_text(gain)] = compare_scores(mine, pairs)   # one Holm family
    doc = {'kind': 'quadsitl disturbance sweep', 'command': command, 'tuned': tuned,
           'retrained': retrained,
           'gains': gains, 'groups': {gain_text(g): group_name(g) for g in gains},
           'cases': list(cases), 'seeds': list(seeds), 'duration_s': duration_s,
           'flight_count': len(scores), 'flights': scores, 'summary': summaries,
           'comparisons': comparisons, 'failures': sweep['failures'],
           'throughput': {'wall_s': sweep['wall_s'], 'sim_s': sweep['sim_s']}}
    doc['ordering'] = ordering(summaries, comparisons, gains, tuned, cases)
    doc['implied_gains'] = implied_gains(summaries, gains, tuned, cases)
    doc['wall_s'] = time.perf_counter() - started
    (out / 'disturbance.json').write_text(json.dumps(doc, indent=1, sort_keys=True) + '\n')
    return doc
