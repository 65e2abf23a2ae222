"""Scores of a flight: Table 4's MSE per observer and state, and what the figures show.

Everything is computed from the flight's messages alone: those recorded in its bag (the
bag is the evidence, so `quad score BAG --format json` prints exactly the run's
score.json), or the same messages received as the in-process engine sends them
(`FlightData.receiving`, a flight scored without a bag), through the same per-message
code, so both give the same score.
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
from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES

from ..record.bag import BagError, open_bag

SCHEMA_VERSION = 1
TRACKING_WINDOW_START_S = 10.0
ANGLE_NAMES = {'phi', 'theta', 'psi'}
CONTROL_NAMES = ('U1', 'U2', 'U3', 'U4')


class ScoreError(Exception):
    """The bag cannot be scored (with what could still be read)."""


#: The topics the scorer reads besides the estimates (/observers/<name>/estimate).
SCORED_TOPICS = frozenset({T.TRUTH, T.MEASUREMENT, T.REFERENCE, T.CONTROL, T.DIAGNOSTICS,
                           T.FEEDBACK})
#: What a message the scorer cannot take raises (it is skipped and counted as a problem).
_UNDECODABLE = (C.MessageError, ValueError, TypeError, RuntimeError, AttributeError)


def _scored_type(topic: str) -> str | None:
    """The graph's type of a topic the scorer reads, None for a topic it leaves alone."""
    if topic in SCORED_TOPICS:
        return T.MESSAGE_TYPES[topic]
    if T.observer_from_topic(topic) is not None:
        return T.ESTIMATE_TYPE
    return None


def _type_name(msg) -> str:
    """'pkg/msg/Type' of an rclpy message object (e.g. nav_msgs/msg/Odometry)."""
    cls = type(msg)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


class FlightData:
    """The decoded per-step series of one flight, keyed by step stamps (ns).

    Two sources, one per-message path (`add_message`): a bag (``FlightData(bag_path)``,
    each message deserialized) or a flight's messages as they are sent
    (`FlightData.receiving(cfg)`, fed by the in-process engine's ``on_message``, then
    `finish()`): the same messages give the same data, so the same score.

    From a bag, reads what can be read: a truncated bag up to its last complete chunk, a
    bag missing topics without them, a topic of the wrong type not at all; ``problems``
    says what was wrong and what that leaves unscored. Raises ScoreError (never anything
    else for a bad bag) when nothing of a quadsitl flight can be read: not a bag, a foreign
    bag, a bag cut before its first complete chunk.
    """

    def __init__(self, bag_path):
        bag_path = Path(bag_path)
        try:
            reader = open_bag(bag_path)
        except BagError as exc:
            raise ScoreError(str(exc)) from None
        self._begin(bag_path, self._run_metadata(reader),
                    problems=list(getattr(reader, 'problems', [])),
                    complete=bool(getattr(reader, 'complete', True)))
        wanted = {topic: expected for topic, type_name in reader.topics.items()
                  if (expected := self._admit(topic, type_name)) is not None}
        self._topics = dict(reader.topics)
        self._accepted = set(wanted)
        classes = {topic: T.message_class(expected) for topic, expected in wanted.items()}
        last_log = None
        try:
            for topic, _, log_time, data in (reader.messages(sorted(wanted)) if wanted
                                             else ()):
                try:
                    msg = deserialize_message(data, classes[topic])
                except _UNDECODABLE as exc:
                    self._skip(topic, exc)
                else:
                    self._take(topic, msg, log_time)
                last_log = log_time
        except Exception as exc:  # noqa: BLE001 - any reader failure: keep what was read
            self.complete = False
            upto = 'before any message' if last_log is None else (
                f'after log time {last_log / 1e9:.3f} s')
            why = str(exc) if isinstance(exc, BagError) else f'{type(exc).__name__}: {exc}'
            self.problems.append(f'reading stopped {upto}: {why}; scored the messages read '
                                 'before it')
        self._end(reader.message_counts)

    @classmethod
    def receiving(cls, cfg: dict) -> 'FlightData':
        """Empty, to be fed every message of the flight of `cfg` as it is sent, then
        finished: ``data = FlightData.receiving(cfg); fly(cfg, on_message=data.add_message);
        data.finish()``. The run metadata is what the bag would store (`run_metadata`,
        through its JSON), so the data, and the score, equal those of the flight's bag."""
        from ..runinfo import quad_run_record, run_metadata
        data = cls.__new__(cls)
        data._begin(None, cls._parse_run(quad_run_record(run_metadata(cfg))['config']),
                    problems=[], complete=True)
        data._topics = {}
        return data

    def add_message(self, topic: str, msg, log_time: int) -> None:
        """One message of the flight (a received one; a bag's are read in the constructor):
        taken if the scorer reads its topic, skipped (and counted) if it cannot be."""
        if topic not in self._topics:
            self._topics[topic] = _type_name(msg)
            if self._admit(topic, self._topics[topic]) is not None:
                self._accepted.add(topic)
        if topic in self._accepted:
            self._take(topic, msg, log_time)

    def finish(self) -> 'FlightData':
        """After the last received message: the same checks as a bag's (ScoreError if
        nothing can be scored). Returns self."""
        if not self._finished:
            self._end(dict)      # (message counts: only asked of a bag cut short)
        return self

    # --- the one path of every message, whatever its source --------------------------
    def _begin(self, bag_path, run, problems: list, complete: bool) -> None:
        self.bag_path = bag_path
        self.problems = problems
        self.complete = complete
        self.run = run
        self.truth: dict[int, np.ndarray] = {}
        self.measurement: dict[int, np.ndarray] = {}
        self.reference: dict[int, np.ndarray] = {}
        self.control: dict[int, np.ndarray] = {}
        self.estimates: dict[str, dict[int, np.ndarray]] = {}
        self.events: list[dict] = []
        self.plant_health: dict = {}        # the plant's last health report (str values)
        self.feedback: list[tuple[int, str]] = []
        self._accepted: set[str] = set()    # received topics the scorer reads
        self._undecodable: dict[str, int] = {}
        self._first_error = None
        self._finished = False

    def _admit(self, topic: str, type_name) -> str | None:
        """The expected type of a scored topic recorded with the graph's type ('pkg/Type'
        accepted for 'pkg/msg/Type'); a scored topic of another type is a problem (None),
        topics of no interest are left alone (None)."""
        expected = _scored_type(topic)
        if expected is None:
            return None
        if type_name not in (expected, expected.replace('/msg/', '/')):
            self.problems.append(f'{topic} has type {type_name or "(no schema)"}, not '
                                 f'{expected}: its messages were skipped')
            return None
        try:
            T.message_class(expected)
        except ValueError as exc:  # pragma: no cover - the graph's own types
            self.problems.append(f'{topic}: {exc}: its messages were skipped')
            return None
        return expected

    def _take(self, topic, msg, log_time) -> None:
        try:
            self._add(topic, msg, log_time)
        except _UNDECODABLE as exc:
            self._skip(topic, exc)

    def _skip(self, topic, exc) -> None:
        self._undecodable[topic] = self._undecodable.get(topic, 0) + 1
        self._first_error = self._first_error or f'{topic}: {exc}'

    def _end(self, message_counts) -> None:
        bad = self._undecodable
        if bad:
            self.problems.append(
                f'{sum(bad.values())} messages could not be decoded and were skipped ('
                + ', '.join(f'{t}: {n}' for t, n in sorted(bad.items()))
                + f'; first: {self._first_error})')
        self._drop_foreign_stamps()
        self._check(message_counts)
        self._finished = True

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

    @classmethod
    def _run_metadata(cls, reader) -> dict | None:
        meta = reader.metadata('quad_run')
        if not meta or 'config' not in meta:
            return None
        return cls._parse_run(meta['config'])

    @staticmethod
    def _parse_run(text: str) -> dict:
        """The quad_run record's JSON; {'_unreadable': True} if not a run's."""
        try:
            run = json.loads(text)
        except ValueError:
            run = None
        if not isinstance(run, dict) or not isinstance(run.get('config', {}), dict):
            return {'_unreadable': True}
        return run

    def _check(self, message_counts) -> None:
        """Problems for what is missing, or ScoreError if nothing can be scored
        (message_counts() -> {topic: n}: what the source holds)."""
        path = self.bag_path if self.bag_path is not None else 'the flight\'s messages'
        if not (self.truth or self.measurement or self.estimates or self.control
                or self.reference):
            topics = self._topics
            if not self.complete:
                why = ('the bag is cut short and holds no complete chunk of flight data'
                       if not any(message_counts().values()) else
                       'the bag is cut short and its readable part holds no flight data')
            elif not topics:
                why = 'the bag holds no topics'
            elif not self._accepted:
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
            err = wrap_angle_error(err)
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
                    err = wrap_angle_error(err)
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
    return _unscored(run, reason)


def _unscored(run: dict, reason: str) -> dict:
    if run.get('_unreadable'):
        run = {}
    return {'schema': SCHEMA_VERSION, 'case': run.get('case'), 'seed': run.get('seed'),
            'duration_s': _dig(run, 'config', 'run', 'duration_s'), 'steps': 0,
            'feedback': _dig(run, 'config', 'controller', 'feedback'), 'mse': {},
            'tracking_rmse': {}, 'control': {}, 'events': [], 'outcome': 'aborted',
            'problems': [reason]}


def score_received(data: FlightData) -> dict:
    """score.json's dict of a flight received message by message (`FlightData.receiving`,
    fed to the end): the score its bag would get, the unscored score if nothing can be."""
    try:
        return score_flight(data.finish())
    except ScoreError as exc:
        return _unscored(data.run or {}, str(exc))


def write_score_files(out_dir, score: dict) -> dict:
    """score.json and table.md of a run folder, from its score; returns the score."""
    out_dir = Path(out_dir)
    (out_dir / 'score.json').write_text(json.dumps(score, indent=1, sort_keys=True) + '\n')
    (out_dir / 'table.md').write_text(format_table(score))
    return score


def write_run_scores(out_dir, bag_dir) -> dict:
    """score.json and table.md of a run folder, scored from its bag."""
    try:
        score = score_bag(bag_dir)
    except ScoreError as exc:   # e.g. a flight aborted before its first step: say so
        score = unscored_score(bag_dir, str(exc))
    return write_score_files(out_dir, score)
