"""Scores of a flight: Table 4's MSE per observer and state, and what the figures show.

Everything is computed from the flight's messages alone, as `flightdata.FlightData` reads
them: those recorded in its bag (the bag is the evidence, so `quad score BAG --format json`
prints exactly the run's score.json), or the same messages received as the in-process
engine sends them (`FlightData.receiving`, a flight scored without a bag), through the same
decoders, so both give the same score (how a bag is read, fast, into `Series`:
evaluate/flightdata.py).
MSE = mean over samples of (x_true - x_hat)^2 per state (the paper's MATLAB mean()), over
the samples where both exist (an observer's active window); angle errors are wrapped.
Beyond Table 4 (issue 14, additive sections of schema 1): ``mse_rates``, the same MSE of the
six rate estimates (x_dot .. psi_dot, world velocity and Euler rates, not wrapped), and
``convergence``, each observer's time to converge after its reset (`convergence_row`).
A flight with live parameter changes (`param` events, `live_changes`) also gets
``segments``: the flight split at each change, each scored as the whole flight's ``mse`` and
``tracking_rmse`` (docs/protocol.md "Live parameter changes"); no such key otherwise.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES, RATE_INDICES

from ..record.bag import BagError, open_bag
from .flightdata import FlightData, ScoreError, Series, keep_for_load, resolve_bag_path

SCHEMA_VERSION = 1
TRACKING_WINDOW_START_S = 10.0
ANGLE_NAMES = {'phi', 'theta', 'psi'}
CONTROL_NAMES = ('U1', 'U2', 'U3', 'U4')
#: The rate estimates of `mse_rates`, paper order (indices RATE_INDICES of the state).
RATE_NAMES = ('x_dot', 'y_dot', 'z_dot', 'phi_dot', 'theta_dot', 'psi_dot')
#: The trailing window of the rolling RMS of `convergence_row`.
CONVERGENCE_WINDOW_S = 1.0
NEVER = 'never'


def _window_mask(stamps: np.ndarray, window):
    if window is None:
        return np.ones(len(stamps), bool)
    t = stamps / 1e9
    return (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)


def _common(a: Series, b: Series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps both have, sorted; their rows in a; in b)."""
    stamps, ia, ib = np.intersect1d(a.stamps, b.stamps, assume_unique=True,
                                    return_indices=True)
    return stamps, ia, ib


def scored_samples(truth, values, window):
    """(stamps, truth rows, value rows) of the stamps both have within `window`, or None."""
    truth, values = Series.of(truth), Series.of(values)
    stamps, it, iv = _common(truth, values)
    if len(stamps):
        mask = _window_mask(stamps, window)
        stamps, it, iv = stamps[mask], it[mask], iv[mask]
    if not len(stamps):
        return None
    return stamps, truth.array[it], values.array[iv]


def _mse_of(x_true, est, names, stamps) -> dict:
    """{name: MSE of column j} (angle errors wrapped) plus the samples' n and window."""
    row = {}
    for j, name in enumerate(names):
        err = x_true[:, j] - est[:, j]
        if name in ANGLE_NAMES:
            err = wrap_angle_error(err)
        row[name] = float(np.mean(err ** 2))
    row.update(n=int(len(stamps)), t_start=float(stamps[0] / 1e9), t_end=float(stamps[-1] / 1e9))
    return row


def mse_row(truth, values, indices, window=None) -> dict | None:
    """MSE per measured state of `values` (stamp -> vector: a Series or any mapping)
    against truth."""
    samples = scored_samples(truth, values, window)
    if samples is None:
        return None
    stamps, x_true, est = samples
    est = est[:, list(indices)] if est.shape[1] == 12 else est
    return _mse_of(x_true[:, list(MEASURED_INDICES)], est, MEASURED_NAMES, stamps)


def mse_rates_row(truth, values, window=None) -> dict | None:
    """MSE per rate state (x_dot, y_dot, z_dot, phi_dot, theta_dot, psi_dot: indices
    RATE_INDICES of the paper-order state) of `values` (12-wide estimates) against truth,
    over the samples mse_row scores (the stamps both have, within `window`); rates are not
    wrapped. None without such samples or for values that are not 12-wide."""
    array = Series.of(values).array
    if array.ndim != 2 or array.shape[1] != 12:
        return None
    samples = scored_samples(truth, values, window)
    if samples is None:
        return None
    stamps, x_true, est = samples
    return _mse_of(x_true[:, list(RATE_INDICES)], est[:, list(RATE_INDICES)], RATE_NAMES, stamps)


def noise_threshold(run) -> tuple[list | None, str | None]:
    """(sigma per measured channel, None) from the run's stored configuration:
    sqrt(plant.noise.variance[j]) for x, y, z, phi, theta, psi; or (None, why not) when the
    configuration has no readable variance, the noise is disabled or a variance is not > 0
    (then no rolling RMS can fall below it: `convergence` has no threshold)."""
    noise = _dig(run or {}, 'config', 'plant', 'noise')
    variance = noise.get('variance') if isinstance(noise, dict) else None
    if not (isinstance(variance, (list, tuple)) and len(variance) == 6
            and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) for v in variance)):
        return None, ('no plant.noise.variance (6 numbers) in the run\'s configuration: no '
                      'threshold')
    if noise.get('enabled') is False:
        return None, 'measurement noise disabled (plant.noise.enabled false): no threshold'
    if any(v <= 0 for v in variance):
        return None, 'a measurement-noise variance is not > 0: no threshold'
    return [math.sqrt(float(v)) for v in variance], None


def convergence_row(truth, values, sigma, window_s: float = CONVERGENCE_WINDOW_S,
                    reason: str | None = None) -> dict | None:
    """An observer's time to converge after its reset (its first estimate), or 'never'.

    Over the stamps truth and `values` both have (the whole flight, not a score window):
    per measured channel j (x, y, z, phi, theta, psi; angle errors wrapped as in mse_row),
    the rolling RMS at a stamp t is sqrt(mean of err_j^2 over the samples in (t - window_s,
    t]); it counts only from t >= t0 + window_s (t0: the first estimate, so a full window of
    estimates lies behind it). The observer has converged at the first such t from which
    every channel's rolling RMS stays < sigma[j] up to its last estimate. ``t_s`` = t - t0,
    ``t_abs_s`` = t, both 'never' if the last counted window fails or none counts (fewer than
    window_s of estimates); ``final_rms``: the last window's RMS per channel (None if none
    counts). sigma None (no threshold, `reason` says why): t_s and t_abs_s None. Later
    resets (a realtime `late` reset, a restart under the same name) are not separated: the
    clock starts at the first estimate. None if truth and values share no stamp."""
    truth, values = Series.of(truth), Series.of(values)
    stamps, it, iv = _common(truth, values)
    if not len(stamps):
        return None
    est = values.array[iv]
    est = est[:, list(MEASURED_INDICES)] if est.shape[1] == 12 else est
    err = truth.array[it][:, list(MEASURED_INDICES)] - est
    for j, name in enumerate(MEASURED_NAMES):
        if name in ANGLE_NAMES:
            err[:, j] = wrap_angle_error(err[:, j])
    e2 = err ** 2
    n = len(stamps)
    width = int(round(window_s * 1e9))
    t0 = int(stamps[0])
    lo = np.searchsorted(stamps, stamps - width, side='right')     # window: stamps[lo..i]
    count = np.arange(1, n + 1) - lo
    first = int(np.searchsorted(stamps, t0 + width, side='left'))  # first counted window
    row = {'t_s': NEVER, 't_abs_s': NEVER, 'reset_t_s': t0 / 1e9,
           't_end': float(stamps[-1] / 1e9), 'n': int(n), 'window_s': float(window_s),
           'threshold': None if sigma is None else [float(s) for s in sigma],
           'final_rms': None}
    if first < n:
        last = e2[lo[-1]:]
        row['final_rms'] = [float(v) for v in np.sqrt(np.mean(last, axis=0))]
    if sigma is None:
        row.update(t_s=None, t_abs_s=None, reason=reason or 'no threshold')
        return row
    if first >= n:
        return row
    sig = np.asarray(sigma, dtype=float)
    # Cumulative sums of the squared errors, each capped at twice the largest window's
    # count times sigma^2: a capped sample alone puts its window above the threshold (as it
    # was), and the sums stay small enough that their differences keep their precision
    # after a diverging stretch; a non-finite error counts as capped.
    cap = 2.0 * float(count.max()) * sig ** 2
    e2c = np.where(np.isfinite(e2), np.minimum(e2, cap), cap)
    sums = np.concatenate([np.zeros((1, e2c.shape[1])), np.cumsum(e2c, axis=0)])
    mean_sq = (sums[1:] - sums[lo]) / count[:, None]
    rms = np.sqrt(np.maximum(mean_sq, 0.0))
    ok = (rms < sig).all(axis=1)[first:]
    bad = np.flatnonzero(~ok)
    if not len(bad):
        at = first
    elif bad[-1] == len(ok) - 1:
        return row
    else:
        at = first + int(bad[-1]) + 1
    row.update(t_s=(int(stamps[at]) - t0) / 1e9, t_abs_s=float(stamps[at] / 1e9))
    return row


def _dig(mapping, *keys):
    """mapping[k0][k1]... or None when a level is missing or not a mapping."""
    for key in keys:
        if not isinstance(mapping, dict):
            return None
        mapping = mapping.get(key)
    return mapping


def _mse_rows(data: FlightData, truth, window) -> dict:
    """score.json's `mse`: each observer's row (not the oracle's) and the measurement's,
    over `window` (None: every sample)."""
    mse = {}
    for name in sorted(data.estimates):
        if name == T.ORACLE_NAME:
            continue                      # the oracle is never scored as an observer
        row = mse_row(truth, data.estimates[name], MEASURED_INDICES, window)
        if row is not None:
            mse[name] = row
    meas = mse_row(truth, data.measurement, range(6), window)
    if meas is not None:
        mse['measurement'] = meas
    return mse


def _tracking_rmse(truth: Series, reference: Series, t0: float, t1: float) -> dict:
    """RMS of reference - truth in x, y, z, psi (wrapped) over the stamps both have in
    [t0, t1] s, with that `window`; {} without such stamps."""
    tracking = {}
    ref_stamps, it, ir = _common(truth, reference)
    if len(ref_stamps):
        mask = (ref_stamps / 1e9 >= t0 - 1e-12) & (ref_stamps / 1e9 <= t1 + 1e-12)
        sel = ref_stamps[mask]
        if len(sel):
            x = truth.array[it[mask]]
            r = reference.array[ir[mask]]
            for name, i in (('x', 0), ('y', 2), ('z', 4), ('psi', 10)):
                err = r[:, i] - x[:, i]
                if name == 'psi':
                    err = wrap_angle_error(err)
                tracking[name] = float(math.sqrt(np.mean(err ** 2)))
            tracking['window'] = [float(sel[0] / 1e9), float(sel[-1] / 1e9)]
    return tracking


def live_changes(events) -> tuple[list[dict], list[str]]:
    """The live parameter changes of a flight (docs/protocol.md "Live parameter changes"),
    from its `param` events (FlightData.events, or any dicts with node, kind, detail):
    ([{'node', 'step', 'changes'}] sorted by step, then node, in the order the events came
    otherwise; step and changes are the detail's, quad_msgs_py.parameters.parse_param_detail),
    problems for a `param` event whose detail is not one)."""
    from quad_msgs_py.parameters import parse_param_detail
    out, problems = [], []
    for event in events:
        if event.get('kind') != 'param':
            continue
        try:
            step, changes = parse_param_detail(event.get('detail'))
        except ValueError as exc:
            problems.append(f"param event of {event.get('node', '?')} at t = "
                            f"{event.get('t', float('nan')):.3f} s not read: {exc}")
            continue
        out.append({'node': event.get('node'), 'step': step, 'changes': changes})
    out.sort(key=lambda c: (c['step'], str(c['node'])))
    return out, problems


def _segments(data: FlightData, changes: list[dict], rate, stamps: np.ndarray, window,
              tracking_window, problems: list) -> list[dict]:
    """score.json's `segments`: the flight split at each distinct step of a live change
    (docs/protocol.md "Live parameter changes"), each scored as the whole flight's `mse`
    (and `tracking_rmse`) rows are, over its steps (within `window` and, for the tracking,
    the whole flight's tracking window)."""
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        problems.append('live parameter changes, but no rate_hz in the run configuration: '
                        'no segments')
        return []
    if not len(stamps):
        return []
    n_steps = int(round(int(stamps[-1]) * rate / 1e9)) + 1
    after = [c for c in changes if c['step'] >= n_steps]
    for c in after:
        problems.append(f"live change of {c['node']} from step {c['step']}, after the "
                        f'flight\'s last step {n_steps - 1}: in no segment')
    starts = sorted({0} | {c['step'] for c in changes if c['step'] < n_steps})
    truth, reference = Series.of(data.truth), Series.of(data.reference)
    out = []
    for a, b in zip(starts, starts[1:] + [n_steps]):
        t_a, t_last = C.stamp_ns(a, rate) / 1e9, C.stamp_ns(b - 1, rate) / 1e9
        lo, hi = (t_a, t_last) if window is None else (max(t_a, window[0]),
                                                       min(t_last, window[1]))
        mse = _mse_rows(data, truth, (lo, hi)) if lo <= hi else {}
        t0, t1 = max(t_a, tracking_window[0]), min(t_last, tracking_window[1])
        out.append({'from_step': a, 'to_step': b, 'from_s': t_a,
                    'to_s': C.stamp_ns(b, rate) / 1e9,
                    'changes': [c for c in changes if c['step'] == a],
                    'mse': mse,
                    'tracking_rmse': _tracking_rmse(truth, reference, t0, t1) if t0 <= t1
                    else {}})
    return out


def score_flight(data: FlightData, window=None) -> dict:
    run = data.run or {}
    problems = list(data.problems)
    rate = _dig(run, 'config', 'run', 'rate_hz')
    duration = _dig(run, 'config', 'run', 'duration_s')
    rate = rate if isinstance(rate, (int, float)) else None
    duration = duration if isinstance(duration, (int, float)) else None
    mse = _mse_rows(data, data.truth, window)
    # Issue 14: the rate estimates' MSE (as mse's, same window) and the time to converge
    # after the reset (the whole flight), for the same observers (not the measurement).
    mse_rates, convergence = {}, {}
    sigma, no_threshold = noise_threshold(run)
    for name in sorted(data.estimates):
        if name == T.ORACLE_NAME:
            continue
        row = mse_rates_row(data.truth, data.estimates[name], window)
        if row is not None:
            mse_rates[name] = row
        row = convergence_row(data.truth, data.estimates[name], sigma, reason=no_threshold)
        if row is not None:
            convergence[name] = row

    # Steps: the truth's; without truth, the longest per-step series the bag holds.
    truth, reference = Series.of(data.truth), Series.of(data.reference)
    stepped = truth if len(truth) else max(
        [Series.of(data.measurement), Series.of(data.control), reference,
         *map(Series.of, data.estimates.values())], key=len)
    stamps = stepped.stamps
    t_end = float(stamps[-1] / 1e9) if len(stamps) else 0.0
    t0 = TRACKING_WINDOW_START_S if window is None else window[0]
    t1 = t_end if window is None else window[1]
    tracking = _tracking_rmse(truth, reference, t0, t1)
    control = {}
    controls = Series.of(data.control)
    if len(controls):
        U = controls.array[_window_mask(controls.stamps, window)]
        if len(U):
            for j, name in enumerate(CONTROL_NAMES):
                control[name] = {'total_variation': float(np.sum(np.abs(np.diff(U[:, j])))),
                                 'rms': float(math.sqrt(np.mean(U[:, j] ** 2)))}

    events = sorted(data.events, key=lambda e: (e['t'], e['kind'], e['detail']))
    events = [{'t': e['t'], 'kind': e['kind'], 'detail': e['detail']} for e in events]
    expected = int(round(duration * rate)) if duration and rate else None
    if any(e['kind'] == 'diverged' for e in events):
        outcome = 'diverged'
    elif expected is not None and len(stamps) < expected:
        outcome = 'aborted'
    else:
        outcome = 'completed'
    if not getattr(data, 'complete', True) and len(stamps):
        if expected is not None and len(stamps) >= expected:
            problems.append(f'unfinished bag, but all {expected} expected steps were read '
                            'and scored')
        else:
            of = f', of the {expected} expected ({duration:g} s)' if expected else ''
            problems.append(f'incomplete bag: scored the {len(stamps)} steps up to t = '
                            f'{t_end:.3f} s that could be read{of}'
                            + ('; outcome aborted because steps are missing'
                               if outcome == 'aborted' else ''))
    if window is not None and data.truth and not mse:
        problems.append(f'window [{window[0]:g}, {window[1]:g}] s holds no scored samples '
                        f'(the bag has steps from {stamps[0] / 1e9:.3f} to {t_end:.3f} s)')
    feedback = _dig(run, 'config', 'controller', 'feedback')
    if not isinstance(feedback, str):
        feedback = data.feedback[0][1] if data.feedback else None
    case = run.get('case', _dig(run, 'config', 'run', 'case'))
    seed = run.get('seed', _dig(run, 'config', 'run', 'seed'))
    result = {'schema': SCHEMA_VERSION, 'case': case, 'seed': seed, 'duration_s': duration,
              'steps': int(len(stamps)), 'feedback': feedback, 'mse': mse,
              'tracking_rmse': tracking, 'control': control, 'events': events,
              'outcome': outcome, 'plant': _plant_counts(data.plant_health),
              'mse_rates': mse_rates, 'convergence': convergence}
    stale = _stale_counts(data, rate)
    if stale:
        result['stale'] = stale
    if any(e['kind'] == 'param' for e in data.events):
        changes, unread = live_changes(data.events)
        problems += unread
        segments = _segments(data, changes, rate, stamps, window, (t0, t1), problems)
        if segments:
            result['segments'] = segments
    if window is not None:
        result['window'] = [float(window[0]), float(window[1])]
    if problems:
        result['problems'] = problems
    return result


def _stale_counts(data, rate) -> dict:
    """Realtime: the steps each acting node skipped as stale (docs/protocol.md "Realtime"),
    as it last reported them (`stale_steps` at `step` in its health), beside the count read
    from the bag over the same steps: the controller's steps without a command, an observer's
    steps without an estimate from its first one on (its `nan` steps, not published, not
    counted). {} in lockstep (no node reports stale steps)."""
    out = {}
    try:
        rate = float(rate)
    except (TypeError, ValueError):
        return out
    for node, values in sorted(data.health.items()):
        try:
            reported, at = int(values['stale_steps']), int(values['step'])
        except (KeyError, ValueError):
            continue
        if node == 'controller':
            series = Series.of(data.control)
        elif node in data.estimates:
            series = Series.of(data.estimates[node])
        else:
            continue
        steps = np.unique(np.rint(series.stamps * rate / 1e9).astype(np.int64))
        first = 0 if node == 'controller' or not len(steps) else int(steps[0])
        held = int(np.count_nonzero((steps >= first) & (steps <= at)))
        nan_steps = sum(1 for e in data.events if e['kind'] == 'nan'
                        and e.get('node', node) == node and e['t'] <= at / rate + 1e-9)
        out[node] = {'stale_steps': reported, 'at_step': at,
                     'bag_stale_steps': max(0, at - first + 1 - held - nan_steps)}
    return out


def _plant_counts(values: dict) -> dict:
    """late_commands (realtime: commands held because they came late) and timeouts, as
    the plant last reported them, and in realtime max_late_ms (how long after it was due the
    latest-arriving held command came), sim_lag_ms and max_sim_lag_ms (how far sim time ran
    behind wall time: at the end, at worst) and slipped_steps (steps the plant could not
    catch up, quad_plant.pacer); {} if the bag holds no plant health."""
    out = {}
    for key, kind in (('late_commands', int), ('timeouts', int), ('max_late_ms', float),
                      ('sim_lag_ms', float), ('max_sim_lag_ms', float),
                      ('slipped_steps', int)):
        try:
            out[key] = kind(values[key])
        except (KeyError, ValueError):
            pass
    return out


def score_bag(bag_path, window=None, *, keep: bool = False) -> dict:
    """score.json's dict for one bag (or run folder); `window` = (t0, t1) s or None.
    Raises ScoreError, with the reason, when nothing can be scored. keep=True: keep the
    decoded data for one `FlightData.load` of the same bag (the plots after a flight)."""
    path = resolve_bag_path(bag_path)
    keep_for_load(path, None)        # the flight kept before is dropped first
    data = FlightData(path)
    if keep:
        keep_for_load(path, data)
    return score_flight(data, window)


def format_table(score: dict) -> str:
    """Table 4 layout: a row per state, a column per observer and the measurement."""
    columns = [n for n in score['mse'] if n != 'measurement'] + (
        ['measurement'] if 'measurement' in score['mse'] else [])
    head = f"MSE, case {score.get('case')}, seed {score.get('seed')} ({score['outcome']})"
    lines = [head, '', '| state | ' + ' | '.join(columns) + ' |',
             '|---|' + '---|' * len(columns)]
    for state in MEASURED_NAMES if columns else ():
        unit = 'rad^2' if state in ANGLE_NAMES else 'm^2'
        cells = [f"{score['mse'][c][state]:.3e}" for c in columns]
        lines.append(f'| {state} ({unit}) | ' + ' | '.join(cells) + ' |')
    full = score['mse'].get('measurement', {})
    partial = [f"{c} [{score['mse'][c]['t_start']:.3f}, {score['mse'][c]['t_end']:.3f}] s"
               for c in columns if c != 'measurement' and full and
               (score['mse'][c]['t_start'], score['mse'][c]['t_end'])
               != (full['t_start'], full['t_end'])]
    if partial:
        lines += ['', 'scored over the time they ran: ' + ', '.join(partial)]
    tr = score.get('tracking_rmse') or {}
    if tr:
        lines += ['', 'tracking RMSE over [{:.1f}, {:.1f}] s: '.format(*tr['window'])
                  + ', '.join(f'{k} {tr[k]:.3f}' for k in ('x', 'y', 'z', 'psi'))]
    if score.get('control'):
        lines.append('control total variation: ' + ', '.join(
            f"{k} {v['total_variation']:.3g}" for k, v in score['control'].items()))
    plant = score.get('plant') or {}
    if plant.get('late_commands') or plant.get('timeouts') or plant.get('slipped_steps'):
        lag = (f", sim time up to {plant['max_sim_lag_ms']:.1f} ms behind wall, "
               f"{plant.get('slipped_steps', 0)} steps slipped"
               if 'max_sim_lag_ms' in plant else '')
        lines.append(f"plant: {plant.get('late_commands', 0)} late commands held, "
                     f"{plant.get('timeouts', 0)} timeouts{lag}")
    segments = score.get('segments') or []
    if segments:
        lines += ['', 'Per segment (live changes): MSE x, y, z, phi, theta, psi']
        for seg in segments:
            what = '; '.join(f"{c['node']} {json.dumps(c['changes'], sort_keys=True)}"
                             for c in seg['changes']) or 'as configured'
            tr = seg.get('tracking_rmse') or {}
            track = (', tracking RMSE ' + ', '.join(f'{k} {tr[k]:.3f}' for k in
                                                    ('x', 'y', 'z', 'psi'))) if tr else ''
            lines.append(f"  [{seg['from_s']:.3f}, {seg['to_s']:.3f}) s, steps "
                         f"{seg['from_step']}-{seg['to_step'] - 1}: {what}{track}")
            for name, row in seg['mse'].items():
                if name != 'measurement':
                    lines.append(f'    {name}: ' + ' '.join(f'{row[state]:.3e}'
                                                         for state in MEASURED_NAMES))
    lines.append(f"events: {len(score['events'])}")
    for e in score['events'][:20]:
        lines.append(f"  t={e['t']:.3f} {e['kind']}: {e['detail']}")
    return '\n'.join(lines) + '\n'


def format_csv(score: dict) -> str:
    lines = ['observer,state,mse,n,t_start,t_end']
    for name, row in score['mse'].items():
        for state in MEASURED_NAMES:
            lines.append(f"{name},{state},{row[state]!r},{row['n']},{row['t_start']},{row['t_end']}")
    return '\n'.join(lines) + '\n'


def unscored_score(bag_path, reason: str) -> dict:
    """The score.json of a run whose bag holds nothing to score: no rows, outcome aborted,
    the reason in problems; case, seed and duration from the bag's quad_run if readable."""
    run = {}
    try:
        run = FlightData._run_metadata(open_bag(bag_path)) or {}
    except BagError:
        pass
    return unscored_of_run(run, reason)


def unscored_of_run(run: dict, reason: str) -> dict:
    """The unscored score (see unscored_score) of a flight whose quad_run record is `run`."""
    if run.get('_unreadable'):
        run = {}
    return {'schema': SCHEMA_VERSION, 'case': run.get('case'), 'seed': run.get('seed'),
            'duration_s': _dig(run, 'config', 'run', 'duration_s'), 'steps': 0,
            'feedback': _dig(run, 'config', 'controller', 'feedback'), 'mse': {},
            'tracking_rmse': {}, 'control': {}, 'events': [], 'outcome': 'aborted',
            'mse_rates': {}, 'convergence': {}, 'problems': [reason]}


def score_received(data: FlightData) -> dict:
    """score.json's dict of a flight received message by message (`FlightData.receiving`,
    fed to the end): the score its bag would get, the unscored score if nothing can be."""
    try:
        return score_flight(data.finish())
    except ScoreError as exc:
        return unscored_of_run(data.run or {}, str(exc))


def write_score_files(out_dir, score: dict) -> dict:
    """score.json and table.md of a run folder, from its score; returns the score."""
    out_dir = Path(out_dir)
    (out_dir / 'score.json').write_text(json.dumps(score, indent=1, sort_keys=True) + '\n')
    (out_dir / 'table.md').write_text(format_table(score))
    return score


def write_run_scores(out_dir, bag_dir) -> dict:
    """score.json and table.md of a run folder, scored from its bag."""
    try:
        score = score_bag(bag_dir, keep=True)   # kept for the plots that follow
    except ScoreError as exc:   # e.g. a flight aborted before its first step: say so
        score = unscored_score(bag_dir, str(exc))
    return write_score_files(out_dir, score)
