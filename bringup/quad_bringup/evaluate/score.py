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
from quad_msgs_py.diagnostics import parse_event, parse_health
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES

from ..record.bag import BagError, open_bag

SCHEMA_VERSION = 1
TRACKING_WINDOW_START_S = 10.0
ANGLE_NAMES = {'phi', 'theta', 'psi'}
CONTROL_NAMES = ('U1', 'U2', 'U3', 'U4')


class ScoreError(Exception):
    """The bag cannot be scored (with what could still be read)."""


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


class FlightData:
    """The decoded per-step series of one bag, keyed by step stamps (ns).

    Reads what can be read: a truncated bag up to its last complete chunk, a bag missing
    topics without them, a topic of the wrong type not at all; ``problems`` says what was
    wrong and what that leaves unscored. Raises ScoreError (never anything else for a bad
    bag) when nothing of a quadsitl flight can be read: not a bag, a foreign bag, a bag cut
    before its first complete chunk.
    """

    def __init__(self, bag_path):
        self.bag_path = Path(bag_path)
        try:
            reader = open_bag(bag_path)
        except BagError as exc:
            raise ScoreError(str(exc)) from None
        self.problems = list(getattr(reader, 'problems', []))
        self.complete = bool(getattr(reader, 'complete', True))
        self.run = self._run_metadata(reader)
        self.truth: dict[int, np.ndarray] = {}
        self.measurement: dict[int, np.ndarray] = {}
        self.reference: dict[int, np.ndarray] = {}
        self.control: dict[int, np.ndarray] = {}
        self.estimates: dict[str, dict[int, np.ndarray]] = {}
        self.events: list[dict] = []
        self.plant_health: dict = {}        # the plant's last health report (str values)
        self.feedback: list[tuple[int, str]] = []
        wanted = self._wanted_topics(reader.topics)
        classes = {topic: T.message_class(expected) for topic, expected in wanted.items()}
        bad: dict[str, int] = {}
        first_error = None
        last_log = None
        try:
            for topic, _, log_time, data in (reader.messages(sorted(wanted)) if wanted
                                             else ()):
                cls = classes[topic]
                try:
                    msg = deserialize_message(data, cls)
                    self._add(topic, msg, log_time)
                except (C.MessageError, ValueError, TypeError, RuntimeError,
                        AttributeError) as exc:
                    bad[topic] = bad.get(topic, 0) + 1
                    first_error = first_error or f'{topic}: {exc}'
                last_log = log_time
        except Exception as exc:  # noqa: BLE001 - any reader failure: keep what was read
            self.complete = False
            upto = 'before any message' if last_log is None else (
                f'after log time {last_log / 1e9:.3f} s')
            why = str(exc) if isinstance(exc, BagError) else f'{type(exc).__name__}: {exc}'
            self.problems.append(f'reading stopped {upto}: {why}; scored the messages read '
                                 'before it')
        if bad:
            self.problems.append(
                f'{sum(bad.values())} messages could not be decoded and were skipped ('
                + ', '.join(f'{t}: {n}' for t, n in sorted(bad.items()))
                + f'; first: {first_error})')
        self._drop_foreign_stamps()
        self._check(reader, wanted)

    def _drop_foreign_stamps(self) -> None:
        """Keep only messages stamped at a step of the flight (a stamp /quad/truth has):
        anything else on a recorded topic (a stamp before step 0, after the end, off the
        step grid) is not part of this flight and must not reach the scores or plots."""
        if not self.truth:
            return
        steps = self.truth.keys()
        dropped = 0
        for series in (self.measurement, self.reference, self.control,
                       *self.estimates.values()):
            foreign = [s for s in series if s not in steps]
            for s in foreign:
                del series[s]
            dropped += len(foreign)
        if dropped:
            self.problems.append(f'{dropped} messages stamped outside the flight\'s steps '
                                 '(no /quad/truth at their stamp) were ignored')

    @staticmethod
    def _run_metadata(reader) -> dict | None:
        meta = reader.metadata('quad_run')
        if not meta or 'config' not in meta:
            return None
        try:
            run = json.loads(meta['config'])
        except ValueError:
            run = None
        if not isinstance(run, dict) or not isinstance(run.get('config', {}), dict):
            return {'_unreadable': True}
        return run

    def _wanted_topics(self, topics: dict) -> dict[str, str]:
        """{topic: type} of the scored topics recorded with the graph's type ('pkg/Type'
        accepted for 'pkg/msg/Type'); a scored topic of another type is a problem, topics of
        no interest are left alone."""
        scored = {T.TRUTH, T.MEASUREMENT, T.REFERENCE, T.CONTROL, T.DIAGNOSTICS, T.FEEDBACK}
        wanted = {}
        for topic, type_name in topics.items():
            if topic in scored:
                expected = T.MESSAGE_TYPES[topic]
            elif T.observer_from_topic(topic) is not None:
                expected = T.ESTIMATE_TYPE
            else:
                continue
            if type_name not in (expected, expected.replace('/msg/', '/')):
                self.problems.append(f'{topic} has type {type_name or "(no schema)"}, not '
                                     f'{expected}: its messages were skipped')
                continue
            try:
                T.message_class(expected)
            except ValueError as exc:  # pragma: no cover - the graph's own types
                self.problems.append(f'{topic}: {exc}: its messages were skipped')
                continue
            wanted[topic] = expected
        return wanted

    def _check(self, reader, wanted: dict) -> None:
        """Problems for what is missing, or ScoreError if nothing can be scored."""
        path = self.bag_path
        if not (self.truth or self.measurement or self.estimates or self.control
                or self.reference):
            topics = getattr(reader, 'topics', {})
            if not self.complete:
                why = ('the bag is cut short and holds no complete chunk of flight data'
                       if not any(reader.message_counts().values()) else
                       'the bag is cut short and its readable part holds no flight data')
            elif not topics:
                why = 'the bag holds no topics'
            elif not wanted:
                why = ('not a quadsitl flight: no topic is a scored graph topic of the graph\'s '
                       'type (/quad/truth, /quad/measurement, /quad/control, '
                       '/observers/<name>/estimate, ...)')
            else:
                why = 'no flight data (/quad/truth, /quad/measurement, estimates, control)'
            listed = ', '.join(f'{t} [{ty or "?"}]' for t, ty in sorted(topics.items())[:8])
            more = f' (+{len(topics) - 8} more)' if len(topics) > 8 else ''
            detail = f'; topics: {listed}{more}' if topics else ''
            notes = f'; {"; ".join(self.problems)}' if self.problems else ''
            raise ScoreError(f'{path}: nothing to score: {why}{detail}{notes}')
        if self.run is None:
            self.problems.append('no quad_run metadata: case, seed and duration unknown')
        elif self.run.get('_unreadable'):
            self.run = None
            self.problems.append('quad_run metadata is not the expected JSON object: case, '
                                 'seed and duration unknown')
        if not self.truth:
            self.problems.append('no /quad/truth messages: nothing to score against, no MSE '
                                 'and no tracking RMSE')
        else:
            if not self.estimates:
                self.problems.append('no observer estimates (/observers/<name>/estimate): '
                                     'only the measurement row is scored'
                                     if self.measurement else 'no observer estimates')
            if not self.measurement:
                self.problems.append('no /quad/measurement messages: no measurement row')
            if not self.reference:
                self.problems.append('no /quad/reference messages: no tracking RMSE')
            configured = (self.run or {}).get('observers')
            if isinstance(configured, list):
                missing = [n for n in configured if isinstance(n, str)
                           and n != T.ORACLE_NAME and n not in self.estimates]
                if missing and self.estimates:
                    self.problems.append('configured observers without estimates in the bag: '
                                         + ', '.join(missing))
        if not self.control:
            self.problems.append('no /quad/control messages: no control effort')

    @classmethod
    def from_record(cls, record, cfg: dict) -> 'FlightData':
        """The same series from an in-process FlightRecord (the scorer then runs unchanged)."""
        data = cls.__new__(cls)
        data.bag_path, data.problems = None, []
        data.run = {'case': cfg['run']['case'], 'seed': cfg['run']['seed'], 'config': cfg}
        stamps = [C.stamp_ns(k, cfg['run']['rate_hz']) for k in range(len(record.t))]
        series = lambda values: dict(zip(stamps, np.asarray(values)))  # noqa: E731
        data.truth, data.measurement = series(record.truth), series(record.measurement)
        data.reference, data.control = series(record.reference), series(record.control)
        data.estimates = {name: {s: v for s, v in series(values).items() if np.all(np.isfinite(v))}
                          for name, values in record.estimates.items()}   # unpublished: NaN
        data.events = [{'t': k / cfg['run']['rate_hz'], 'kind': kind, 'detail': f'{name}: {detail}'}
                       for k, name, kind, detail in record.events]
        if record.outcome == 'diverged':
            data.events.append({'t': len(record.t) / cfg['run']['rate_hz'], 'kind': 'diverged',
                                'detail': record.reason})
        data.feedback = [(0, cfg['controller']['feedback'])]
        data.plant_health = {'late_commands': '0', 'timeouts': '0'}   # lockstep, one process
        return data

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
                health = parse_health(status)
                if health is not None and health['node'] == 'plant':
                    self.plant_health = health['values']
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


def _dig(mapping, *keys):
    """mapping[k0][k1]... or None when a level is missing or not a mapping."""
    for key in keys:
        if not isinstance(mapping, dict):
            return None
        mapping = mapping.get(key)
    return mapping


def score_flight(data: FlightData, window=None) -> dict:
    run = data.run or {}
    problems = list(data.problems)
    rate = _dig(run, 'config', 'run', 'rate_hz')
    duration = _dig(run, 'config', 'run', 'duration_s')
    rate = rate if isinstance(rate, (int, float)) else None
    duration = duration if isinstance(duration, (int, float)) else None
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

    # Steps: the truth's; without truth, the longest per-step series the bag holds.
    stepped = data.truth or max([data.measurement, data.control, data.reference,
                                 *data.estimates.values()], key=len)
    stamps = np.array(sorted(stepped), dtype=np.int64)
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
              'outcome': outcome, 'plant': _plant_counts(data.plant_health)}
    if window is not None:
        result['window'] = [float(window[0]), float(window[1])]
    if problems:
        result['problems'] = problems
    return result


def _plant_counts(values: dict) -> dict:
    """late_commands (realtime: commands held because they came late) and timeouts, as
    the plant last reported them; {} if the bag holds no plant health."""
    out = {}
    for key in ('late_commands', 'timeouts'):
        try:
            out[key] = int(values[key])
        except (KeyError, ValueError):
            pass
    return out


def resolve_bag_path(path) -> Path:
    """A run folder (holding `flight/`, no bag of its own) stands for its bag."""
    path = Path(path)
    if (path.is_dir() and not (path / 'metadata.yaml').exists()
            and not any(path.glob('*.mcap')) and (path / 'flight').is_dir()):
        return path / 'flight'
    return path


def score_bag(bag_path, window=None) -> dict:
    """score.json's dict for one bag (or run folder); `window` = (t0, t1) s or None.
    Raises ScoreError, with the reason, when nothing can be scored."""
    return score_flight(FlightData(resolve_bag_path(bag_path)), window)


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
    if plant.get('late_commands') or plant.get('timeouts'):
        lines.append(f"plant: {plant.get('late_commands', 0)} late commands held, "
                     f"{plant.get('timeouts', 0)} timeouts")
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
    if run.get('_unreadable'):
        run = {}
    return {'schema': SCHEMA_VERSION, 'case': run.get('case'), 'seed': run.get('seed'),
            'duration_s': _dig(run, 'config', 'run', 'duration_s'), 'steps': 0,
            'feedback': _dig(run, 'config', 'controller', 'feedback'), 'mse': {},
            'tracking_rmse': {}, 'control': {}, 'events': [], 'outcome': 'aborted',
            'problems': [reason]}


def write_run_scores(out_dir, bag_dir) -> dict:
    """score.json and table.md of a run folder."""
    out_dir = Path(out_dir)
    try:
        score = score_bag(bag_dir)
    except ScoreError as exc:   # e.g. a flight aborted before its first step: say so
        score = unscored_score(bag_dir, str(exc))
    (out_dir / 'score.json').write_text(json.dumps(score, indent=1, sort_keys=True) + '\n')
    (out_dir / 'table.md').write_text(format_table(score))
    return score
