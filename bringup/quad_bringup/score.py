"""Scores from a bag: Table 4's MSE per observer and state, and what the figures show.

Everything is computed from the recorded messages alone (the bag is the evidence), so
`quad score BAG --format json` prints exactly the run's score.json.
MSE = mean over samples of (x_true - x_hat)^2 per state (the paper's MATLAB mean()), over
the samples where both exist (an observer's active window); angle errors are wrapped.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_msgs_py.diagnostics import parse_event
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES

from .bag import BagError, open_bag

SCHEMA_VERSION = 1
TRACKING_WINDOW_START_S = 10.0
ANGLE_NAMES = {'phi', 'theta', 'psi'}
CONTROL_NAMES = ('U1', 'U2', 'U3', 'U4')


class ScoreError(Exception):
    """The bag cannot be scored (with what could still be read)."""


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


class FlightData:
    """The decoded per-step series of one bag, keyed by step stamps (ns)."""

    def __init__(self, bag_path):
        self.bag_path = Path(bag_path)
        try:
            reader = open_bag(bag_path)
        except BagError as exc:
            raise ScoreError(str(exc)) from None
        self.problems = list(getattr(reader, 'problems', []))
        meta = reader.metadata('quad_run')
        self.run = json.loads(meta['config']) if meta and 'config' in meta else None
        if self.run is None:
            self.problems.append('no quad_run metadata: case, seed and duration unknown')
        self.truth: dict[int, np.ndarray] = {}
        self.measurement: dict[int, np.ndarray] = {}
        self.reference: dict[int, np.ndarray] = {}
        self.control: dict[int, np.ndarray] = {}
        self.estimates: dict[str, dict[int, np.ndarray]] = {}
        self.events: list[dict] = []
        self.feedback: list[tuple[int, str]] = []
        classes = {}
        bad = 0
        for topic, type_name, log_time, data in reader.messages():
            cls = classes.get(type_name)
            if cls is None:
                try:
                    cls = classes[type_name] = T.message_class(type_name)
                except ValueError:
                    continue
            try:
                msg = deserialize_message(data, cls)
                self._add(topic, msg, log_time)
            except (C.MessageError, ValueError, TypeError, RuntimeError):
                bad += 1
        if bad:
            self.problems.append(f'{bad} messages could not be decoded and were skipped')
        if not self.truth:
            self.problems.append('no /quad/truth messages: nothing to score against')

    def _add(self, topic, msg, log_time):
        if topic == T.TRUTH:
            self.truth.setdefault(C.header_ns(msg), C.odometry_to_state(msg))
        elif topic == T.MEASUREMENT:
            self.measurement.setdefault(C.header_ns(msg), C.msg_to_measurement(msg))
        elif topic == T.REFERENCE:
            self.reference.setdefault(C.header_ns(msg), C.odometry_to_state(msg))
        elif topic == T.CONTROL:
            self.control.setdefault(C.header_ns(msg), C.wrench_to_control(msg))
        elif topic == T.DIAGNOSTICS:
            for status in msg.status:
                event = parse_event(status)
                if event is not None:
                    self.events.append(event)
        elif topic == T.FEEDBACK:
            self.feedback.append((log_time, msg.data))
        else:
            name = T.observer_from_topic(topic)
            if name is not None:
                self.estimates.setdefault(name, {}).setdefault(C.header_ns(msg),
                                                               C.odometry_to_state(msg))


def _window_mask(stamps: np.ndarray, window):
    if window is None:
        return np.ones(len(stamps), bool)
    t = stamps / 1e9
    return (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)


def mse_row(truth: dict, values: dict, indices, window=None) -> dict | None:
    """MSE per measured state of `values` (stamp -> vector) against truth."""
    stamps = np.array(sorted(set(truth) & set(values)), dtype=np.int64)
    if len(stamps):
        stamps = stamps[_window_mask(stamps, window)]
    if not len(stamps):
        return None
    x_true = np.array([truth[s] for s in stamps])[:, list(MEASURED_INDICES)]
    est = np.array([values[s] for s in stamps])
    est = est[:, list(indices)] if est.shape[1] == 12 else est
    row = {}
    for j, name in enumerate(MEASURED_NAMES):
        err = x_true[:, j] - est[:, j]
        if name in ANGLE_NAMES:
            err = _wrap(err)
        row[name] = float(np.mean(err ** 2))
    row.update(n=int(len(stamps)), t_start=float(stamps[0] / 1e9), t_end=float(stamps[-1] / 1e9))
    return row


def score_flight(data: FlightData, window=None) -> dict:
    run = data.run or {}
    cfg = run.get('config', {})
    rate = cfg.get('run', {}).get('rate_hz')
    duration = cfg.get('run', {}).get('duration_s')
    mse = {}
    for name in sorted(data.estimates):
        if name == T.ORACLE_NAME:
            continue                      # the oracle is never scored as an observer
        row = mse_row(data.truth, data.estimates[name], MEASURED_INDICES, window)
        if row is not None:
            mse[name] = row
    meas = mse_row(data.truth, data.measurement, range(6), window)
    if meas is not None:
        mse['measurement'] = meas

    stamps = np.array(sorted(data.truth), dtype=np.int64)
    t_end = float(stamps[-1] / 1e9) if len(stamps) else 0.0
    tracking = {}
    ref_stamps = np.array(sorted(set(data.truth) & set(data.reference)), dtype=np.int64)
    t0 = TRACKING_WINDOW_START_S if window is None else window[0]
    t1 = t_end if window is None else window[1]
    if len(ref_stamps):
        sel = ref_stamps[(ref_stamps / 1e9 >= t0 - 1e-12) & (ref_stamps / 1e9 <= t1 + 1e-12)]
        if len(sel):
            x = np.array([data.truth[s] for s in sel])
            r = np.array([data.reference[s] for s in sel])
            for name, i in (('x', 0), ('y', 2), ('z', 4), ('psi', 10)):
                err = r[:, i] - x[:, i]
                if name == 'psi':
                    err = _wrap(err)
                tracking[name] = float(math.sqrt(np.mean(err ** 2)))
            tracking['window'] = [float(sel[0] / 1e9), float(sel[-1] / 1e9)]
    control = {}
    if data.control:
        cs = np.array(sorted(data.control), dtype=np.int64)
        cs = cs[_window_mask(cs, window)]
        U = np.array([data.control[s] for s in cs])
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
    result = {'schema': SCHEMA_VERSION, 'case': run.get('case'), 'seed': run.get('seed'),
              'duration_s': duration, 'steps': int(len(stamps)), 'mse': mse,
              'tracking_rmse': tracking, 'control': control, 'events': events,
              'outcome': outcome}
    if window is not None:
        result['window'] = [float(window[0]), float(window[1])]
    if data.problems:
        result['problems'] = list(data.problems)
    return result


def score_bag(bag_path, window=None) -> dict:
    return score_flight(FlightData(bag_path), window)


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
    tr = score.get('tracking_rmse') or {}
    if tr:
        lines += ['', 'tracking RMSE over [{:.1f}, {:.1f}] s: '.format(*tr['window'])
                  + ', '.join(f'{k} {tr[k]:.3f}' for k in ('x', 'y', 'z', 'psi'))]
    if score.get('control'):
        lines.append('control total variation: ' + ', '.join(
            f"{k} {v['total_variation']:.3g}" for k, v in score['control'].items()))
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


def write_run_scores(out_dir, bag_dir) -> dict:
    """score.json and table.md of a run folder."""
    out_dir = Path(out_dir)
    score = score_bag(bag_dir)
    (out_dir / 'score.json').write_text(json.dumps(score, indent=1, sort_keys=True) + '\n')
    (out_dir / 'table.md').write_text(format_table(score))
    return score
