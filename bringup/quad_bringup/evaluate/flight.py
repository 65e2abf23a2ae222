"""The objects of the Python API (quad_bringup.api, docs/api.md): one flight's series as
arrays with named columns (`TimeSeries`, `Flight`), and many flights' scores (`Scores`) and
their paired comparison (`Comparison`).

A `Flight` wraps the scorer's own reading of the flight (`flightdata.FlightData`: from a bag,
or from the messages an in-process flight sent), so its arrays are what `quad score` scores
and ``Flight.score()`` is `score.score_flight` of that very data: exactly the run's
score.json. pandas is optional (`to_pandas`); nothing here imports it until asked.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from quad_msgs_py import topics as T
from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import ANGLE_INDICES, MEASURED_INDICES, MEASURED_NAMES

from ..errors import QuadError
from .flightdata import FlightData, ScoreError, Series
from .score import CONTROL_NAMES, score_flight, scored_samples

#: The 12 states, in the state vector's order (eq. 1-3: x, x_dot, y, y_dot, ...): world
#: position (m) and velocity (m/s), Euler angles roll phi, pitch theta, yaw psi (rad) and
#: their rates (rad/s). The columns of the truth, the reference and every estimate.
STATE_COLUMNS = ('x', 'x_dot', 'y', 'y_dot', 'z', 'z_dot',
                 'phi', 'phi_dot', 'theta', 'theta_dot', 'psi', 'psi_dot')
#: The measured states (y = C x, eq. 8): the columns of the measurement (m, rad).
MEASUREMENT_COLUMNS = tuple(MEASURED_NAMES)
#: The controller's inputs (eq. 30-36): U1 thrust (N), U2-U4 roll, pitch, yaw torques (N m).
CONTROL_COLUMNS = tuple(CONTROL_NAMES)

_ANGLES = frozenset(STATE_COLUMNS[i] for i in ANGLE_INDICES)

#: The plant's other recorded series, read from the bag when first asked for (the scorer
#: does not read them): name -> (topic, field of quad_msgs_py.wire.decode_many, columns).
#: wind: the gust velocity (m/s, world frame); rotor_speeds: the rotors' applied speeds
#: (rad/s) and rotor_thrusts their thrusts (N); rotor_cmd: the controller's commanded
#: speeds (rad/s).
PLANT_SERIES = {
    'wind': (T.WIND, None, ('wx', 'wy', 'wz')),
    'rotor_speeds': (T.ROTOR_SPEEDS, None, ('w1', 'w2', 'w3', 'w4')),
    'rotor_thrusts': (T.ROTOR_SPEEDS, 'effort', ('T1', 'T2', 'T3', 'T4')),
    'rotor_cmd': (T.ROTOR_CMD, None, ('w1', 'w2', 'w3', 'w4')),
}


def _pandas():
    try:
        import pandas
    except ImportError:
        raise QuadError('to_pandas() needs pandas, an optional extra: pip install pandas '
                        '(or the quad_bringup[pandas] extra)') from None
    return pandas


class TimeSeries:
    """One per-step series with named columns.

    ``stamps`` (n,) int64: the steps' stamps (ns); ``t`` (n,) float64: the same in seconds;
    ``values`` (n, k) float64, row i the value at stamps[i]; ``columns``: the k names.
    ``ts['x']`` is column x, shape (n,); ``ts[['x', 'y']]`` shape (n, 2); ``np.asarray(ts)``
    is ``values``; ``len(ts)`` is n. Units: those of its columns (`STATE_COLUMNS`,
    `MEASUREMENT_COLUMNS`, `CONTROL_COLUMNS`). Read-only views: copy before changing."""

    __slots__ = ('name', 'stamps', 'values', 'columns', '_index')

    def __init__(self, name: str, stamps: np.ndarray, values: np.ndarray, columns):
        self.name = name
        self.stamps = np.asarray(stamps, dtype=np.int64)
        values = np.asarray(values, dtype=float).reshape(len(self.stamps), len(columns))
        self.values = values.view()
        self.values.flags.writeable = False
        self.stamps.flags.writeable = False
        self.columns = tuple(columns)
        self._index = {c: j for j, c in enumerate(self.columns)}

    @classmethod
    def of(cls, name: str, series: Series, columns) -> 'TimeSeries':
        if not len(series):
            return cls(name, np.zeros(0, np.int64), np.zeros((0, len(columns))), columns)
        return cls(name, series.stamps, series.array, columns)

    @property
    def t(self) -> np.ndarray:
        """(n,) seconds."""
        return self.stamps / 1e9

    def __len__(self) -> int:
        return len(self.stamps)

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.values, dtype=dtype)

    def _column(self, name) -> int:
        try:
            return self._index[name]
        except (KeyError, TypeError):
            raise QuadError(f'{self.name}: no column {name!r} (columns: '
                            f'{", ".join(self.columns)})') from None

    def __getitem__(self, key) -> np.ndarray:
        if isinstance(key, (list, tuple)):
            return self.values[:, [self._column(k) for k in key]]
        return self.values[:, self._column(key)]

    def __repr__(self) -> str:
        span = (f', t {self.stamps[0] / 1e9:.3f}..{self.stamps[-1] / 1e9:.3f} s'
                if len(self) else '')
        return f'<TimeSeries {self.name}: {len(self)} x {len(self.columns)}{span}>'

    def to_pandas(self):
        """A pandas DataFrame: index t (s), one column per name (pandas needed)."""
        pd = _pandas()
        return pd.DataFrame(np.array(self.values), columns=list(self.columns),
                            index=pd.Index(self.t, name='t'))


class Flight:
    """One flight: its series, events, configuration and score (from `fly` or `load`).

    Time base: ``stamps`` (N,) int64 ns and ``t`` (N,) s, the flight's steps (those of its
    truth). Series (`TimeSeries`, each on its own stamps, a subset of the steps): ``truth``,
    ``reference`` and ``estimates[name]`` (N, 12) `STATE_COLUMNS`; ``measurement`` (N, 6)
    `MEASUREMENT_COLUMNS`; ``control`` (N, 4) `CONTROL_COLUMNS`. ``observers``: the names
    with estimates. ``events``: dicts {t (s), t_ns, kind, detail, node}, in time order.
    ``config``: the resolved configuration the flight started with (as its bag records
    it). ``outcome``: completed, diverged or aborted. ``problems``: what its bag lacked.
    ``folder`` and ``bag``: its run folder and bag (None for a flight kept in memory)."""

    def __init__(self, data: FlightData, *, folder=None, outcome: str | None = None,
                 reason: str = '', launch=None, score: dict | None = None):
        """data: the flight's FlightData, finished. score: its score.json when it is not
        score_flight(data) (a flight that left nothing to score: the unscored score)."""
        self.data = data
        self.bag = Path(data.bag_path) if data.bag_path is not None else None
        self.folder = Path(folder) if folder is not None else None
        self.config = copy.deepcopy((data.run or {}).get('config') or {})
        self.truth = TimeSeries.of('truth', data.truth, STATE_COLUMNS)
        self.measurement = TimeSeries.of('measurement', data.measurement, MEASUREMENT_COLUMNS)
        self.reference = TimeSeries.of('reference', data.reference, STATE_COLUMNS)
        self.control = TimeSeries.of('control', data.control, CONTROL_COLUMNS)
        self.estimates = {name: TimeSeries.of(name, series, STATE_COLUMNS)
                          for name, series in sorted(data.estimates.items())}
        self.events = sorted((dict(e) for e in data.events),
                             key=lambda e: (e['t'], e['kind'], e['detail']))
        self.problems = list(data.problems)
        self.launch = launch            # the graph's RunResult (quad_bringup.launch.launcher)
        self.wall_s: float | None = None        # how long flying it took (s), if flown here
        self._scores: dict = {}
        self._plant_series: dict[str, TimeSeries] = {}
        if score is not None:
            self._scores[None] = copy.deepcopy(score)
            self.problems = list(score.get('problems') or [])
        self._outcome = outcome
        self.reason = reason

    @property
    def outcome(self) -> str:
        """completed, diverged or aborted: the engine's (the graph's launcher's) if it flew
        here, else its score's."""
        return self._outcome if self._outcome is not None else self.score()['outcome']

    # --- what the flight was -------------------------------------------------------------
    def _run(self, key):
        value = (self.config.get('run') or {}).get(key)
        return value if value is not None else (self.data.run or {}).get(key)

    @property
    def case(self) -> str | None:
        """The plant's parameter case (A, B, C)."""
        return self._run('case')

    @property
    def seed(self) -> int | None:
        return self._run('seed')

    @property
    def duration_s(self) -> float | None:
        """The configured length (s); the flown one is ``t[-1]`` plus a step."""
        return self._run('duration_s')

    @property
    def rate_hz(self) -> float | None:
        return self._run('rate_hz')

    @property
    def feedback(self) -> str | None:
        """The observer that fed the controller at the start."""
        return (self.config.get('controller') or {}).get('feedback')

    @property
    def observers(self) -> tuple[str, ...]:
        return tuple(self.estimates)

    @property
    def stamps(self) -> np.ndarray:
        """(N,) int64 ns: the flight's steps (the truth's; without truth, the longest
        series'), as score.json counts them (`steps`)."""
        if len(self.truth):
            return self.truth.stamps
        return max([self.measurement, self.control, self.reference,
                    *self.estimates.values()], key=len).stamps

    @property
    def t(self) -> np.ndarray:
        """(N,) seconds of the steps."""
        return self.stamps / 1e9

    def __repr__(self) -> str:
        where = f' {self.folder or self.bag}' if (self.folder or self.bag) else ''
        return (f'<Flight case {self.case} seed {self.seed}: {len(self.stamps)} steps, '
                f'observers {", ".join(self.observers) or "none"}, {self.outcome}{where}>')

    # --- what it scored ------------------------------------------------------------------
    def score(self, window=None) -> dict:
        """score.json's dict of this flight (docs/protocol.md "Run folder"): exactly what
        `quad score` prints for its bag with ``--format json``. window: (t0, t1) s, or
        None for the whole flight (`quad score --window T0:T1`). A fresh copy each call."""
        key = None if window is None else (float(window[0]), float(window[1]))
        if key not in self._scores:
            self._scores[key] = score_flight(self.data, key)
        return copy.deepcopy(self._scores[key])

    # --- the plant's other recorded series (from the bag, on first use) ------------------
    @property
    def wind(self) -> TimeSeries:
        """The gust velocity (N, 3), columns wx, wy, wz (m/s, world frame), from the bag."""
        return self.plant_series('wind')

    @property
    def rotor_speeds(self) -> TimeSeries:
        """The rotors' applied speeds (N, 4), columns w1..w4 (rad/s), from the bag."""
        return self.plant_series('rotor_speeds')

    @property
    def rotor_cmd(self) -> TimeSeries:
        """The commanded rotor speeds (N, 4), columns w1..w4 (rad/s), from the bag."""
        return self.plant_series('rotor_cmd')

    def plant_series(self, name: str) -> TimeSeries:
        """One of `PLANT_SERIES` (wind, rotor_speeds, rotor_thrusts, rotor_cmd), read from
        the flight's bag when first asked for, on the flight's steps (the first message per
        stamp; a truncated bag's up to where it can be read). QuadError for a flight kept
        in memory (no bag: the in-process lean path does not make these messages)."""
        if name not in PLANT_SERIES:
            raise QuadError(f'no plant series {name!r} (known: {", ".join(PLANT_SERIES)})')
        if name not in self._plant_series:
            self._plant_series[name] = self._read_plant_series(name)
        return self._plant_series[name]

    def _read_plant_series(self, name: str) -> TimeSeries:
        from quad_msgs_py.wire import decode_many

        from ..record.bag import BagError, open_bag
        topic, field, columns = PLANT_SERIES[name]
        if self.bag is None:
            raise QuadError(f'{name}: this flight has no bag (flown with no_bag): {topic} '
                            'is only recorded in a bag; fly it with a bag to read it')
        try:
            reader = open_bag(self.bag)
        except BagError as exc:
            raise ScoreError(str(exc)) from None
        payloads = []
        try:
            for _, _, _, data in reader.messages([topic]):
                payloads.append(data)
        except Exception:  # noqa: BLE001 - a bag cut short: what could be read before it
            pass
        type_name = T.MESSAGE_TYPES[topic]
        try:
            stamps, values = decode_many(type_name, payloads, field)
        except ValueError:              # a bad message: the others, one by one
            rows = []
            for data in payloads:
                try:
                    rows.append(decode_many(type_name, [data], field))
                except ValueError:
                    continue
            stamps = np.concatenate([r[0] for r in rows]) if rows else np.zeros(0, np.int64)
            values = (np.concatenate([r[1] for r in rows]) if rows
                      else np.zeros((0, len(columns))))
        stamps, first = np.unique(stamps, return_index=True)   # the first per stamp
        values = values[first]
        keep = np.isin(stamps, self.stamps)                    # on the flight's steps
        return TimeSeries(name, stamps[keep], values[keep], columns)

    @property
    def topics(self) -> dict[str, TimeSeries]:
        """The same series by the topic they were recorded from: /quad/truth,
        /quad/measurement, /quad/reference, /quad/control, /observers/<name>/estimate."""
        out = {T.TRUTH: self.truth, T.MEASUREMENT: self.measurement,
               T.REFERENCE: self.reference, T.CONTROL: self.control}
        out.update((T.estimate_topic(name), ts) for name, ts in self.estimates.items())
        return out

    def series(self, name: str) -> TimeSeries:
        """'truth', 'measurement', 'reference', 'control' or an observer's name."""
        fixed = {'truth': self.truth, 'measurement': self.measurement,
                 'reference': self.reference, 'control': self.control}
        if name in fixed:
            return fixed[name]
        if name in self.estimates:
            return self.estimates[name]
        raise QuadError(f'no series {name!r} in this flight (observers: '
                        f'{", ".join(self.observers) or "none"}; also truth, measurement, '
                        'reference, control)')

    def error(self, name: str, window=None) -> TimeSeries:
        """The error x - x_hat of an observer's estimate (or of the measurement:
        ``'measurement'``) against the truth, as the scorer takes it: on the stamps both
        have (within ``window`` (t0, t1) s if given), angle errors wrapped to [-pi, pi].
        Columns: `STATE_COLUMNS` (an estimate) or `MEASUREMENT_COLUMNS`; m, m/s, rad,
        rad/s. ``np.mean(flight.error('mlnn')['x'] ** 2)`` is score()['mse']['mlnn']['x']."""
        values = self.series(name)
        if name in ('truth', 'reference', 'control'):
            raise QuadError(f'error() is of an observer or the measurement, not {name!r}')
        source = self.data.measurement if name == 'measurement' else self.data.estimates[name]
        samples = scored_samples(self.data.truth, source, window)   # the scorer's samples
        if samples is None:
            return TimeSeries(f'{name} error', np.zeros(0, np.int64),
                              np.zeros((0, len(values.columns))), values.columns)
        stamps, truth, estimate = samples
        if name == 'measurement':
            truth = truth[:, list(MEASURED_INDICES)]
        err = truth - estimate
        for j, column in enumerate(values.columns):
            if column in _ANGLES:
                err[:, j] = wrap_angle_error(err[:, j])
        return TimeSeries(f'{name} error', stamps, err, values.columns)

    def plot(self, out_dir) -> list[Path]:
        """The paper's Figures 4-7 of this flight as PNG files in out_dir (what `quad plot`
        writes); returns their paths."""
        from .plot import plot_flight
        return plot_flight(self.data, out_dir)

    def to_pandas(self):
        """One pandas DataFrame of every series on the time base: index t (s), columns
        (series, column) (e.g. ('mlnn', 'theta')), NaN where a series has no row at a
        step (pandas needed)."""
        pd = _pandas()
        stamps = self.stamps
        frames = []
        for ts in (self.truth, self.measurement, self.reference, self.control,
                   *self.estimates.values()):
            rows = np.full((len(stamps), len(ts.columns)), np.nan)
            at = np.searchsorted(stamps, ts.stamps)
            inside = (at < len(stamps)) & (stamps[np.minimum(at, len(stamps) - 1)]
                                           == ts.stamps)
            rows[at[inside]] = ts.values[inside]
            frames.append(pd.DataFrame(rows, columns=pd.MultiIndex.from_product(
                [[ts.name], list(ts.columns)], names=['series', 'column'])))
        frame = pd.concat(frames, axis=1)
        frame.index = pd.Index(stamps / 1e9, name='t')
        return frame


def _mse_rows_long(score: dict) -> list[dict]:
    rows = []
    for observer, row in (score.get('mse') or {}).items():
        for state in MEASURED_NAMES:
            rows.append({'bag': score.get('bag'), 'case': score.get('case'),
                         'seed': score.get('seed'), 'feedback': score.get('feedback'),
                         'outcome': score.get('outcome'), 'observer': observer,
                         'state': state, 'mse': row.get(state), 'n': row.get('n')})
    return rows


class Scores(list):
    """Many flights' score.json dicts (a list; each with 'bag': its path or run name), and
    ``problems``: [{bag, reason, scored}] for each bag not scored (scored False) or scored
    with a warning (True), as `quad score` reports them on stderr."""

    def __init__(self, scores=(), problems=()):
        super().__init__(scores)
        self.problems = list(problems)

    def summary(self) -> dict:
        """Mean and spread over seeds per case, observer and state: the dict `quad score
        BAG...` prints with --format json (docs/protocol.md "Command line")."""
        from .summary import summarise
        return summarise(list(self), self.problems)

    def to_pandas(self):
        """A long pandas DataFrame of every MSE: one row per flight, observer and state,
        columns bag, case, seed, feedback, outcome, observer, state, mse (m^2 or rad^2),
        n (pandas needed)."""
        pd = _pandas()
        return pd.DataFrame([row for score in self for row in _mse_rows_long(score)],
                            columns=['bag', 'case', 'seed', 'feedback', 'outcome', 'observer',
                                     'state', 'mse', 'n'])


class Comparison(dict):
    """The paired comparison of `compare` (docs/statistics.md): the dict `quad score
    --compare A,B --format json` prints. ``['comparisons']``: one row per pair, case and
    state (a, b, case, state, n, mean difference of ln MSE and its interval, ratio, wins,
    p_wilcoxon, p_holm, significant); ``['left_out']``: the flights without both;
    ``problems``: the bags that could not be scored, and warnings ({bag, reason, scored})."""

    def __init__(self, result: dict, problems=()):
        super().__init__(result)
        self.problems = list(problems)

    def table(self) -> str:
        """The text table `quad score --compare` prints."""
        from .paired import format_compare_table
        return format_compare_table(self)

    def csv(self) -> str:
        from .paired import format_compare_csv
        return format_compare_csv(self)

    def to_pandas(self):
        """The comparison rows as a pandas DataFrame (pandas needed)."""
        return _pandas().DataFrame(self['comparisons'])

