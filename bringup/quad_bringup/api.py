"""quadsitl's Python API: fly, load, score, sweep and compare from a script or a notebook
(docs/api.md).

    from quad_bringup import api as quad
    flight = quad.fly(case='A', seed=1, duration=20, observers='mlnn,smo', feedback='mlnn',
                      engine='inprocess', out='runs/a-1')
    flight.estimates['mlnn']['theta']          # (N,) rad
    flight.score()['mse']['mlnn']['theta']      # what runs/a-1/score.json holds
    quad.load('runs/a-1').error('smo')['x']     # x - x_hat (m) on the scored stamps

The keywords are the command line's options (`--no-wind` is ``no_wind=True``, `--set K=V`
is ``set={'K': value}``), and `quad fly`, `quad score` and `quad sweep` are built on these
functions: what the command computes, this returns. Every error a user can act on is a
`QuadError` whose message is what the command prints.
"""
from __future__ import annotations

import shutil
import time
from pathlib import Path

from .config import ConfigError
from .config.options import CONFIG_OPTIONS, check_options, configure_with
from .errors import QuadError, RunFolderExists
from .evaluate.flight import (CONTROL_COLUMNS, MEASUREMENT_COLUMNS, STATE_COLUMNS, Comparison,
                              Flight, Scores, TimeSeries)
from .evaluate.flightdata import ScoreError

__all__ = ['fly', 'load', 'score', 'sweep', 'compare', 'configure',
           'Flight', 'TimeSeries', 'Scores', 'Sweep', 'Comparison',
           'STATE_COLUMNS', 'MEASUREMENT_COLUMNS', 'CONTROL_COLUMNS',
           'QuadError', 'ConfigError', 'ScoreError', 'RunFolderExists']

#: What `fly` takes besides CONFIG_OPTIONS.
FLY_OPTIONS = {
    **CONFIG_OPTIONS,
    'engine': "'graph' (default: the node graph over DDS, as `quad fly`) or 'inprocess' "
              '(the same classes in this process, the same numbers)',
    'out': 'the run folder (default runs/<timestamp>; none is written for an in-process '
           'flight with no_bag and no out)',
    'no_bag': 'True: no bag; the flight is scored from its messages (in-process engine)',
    'quiet': 'True: no progress line',
    'foxglove': 'a port: the live view in the Foxglove app (graph engine; docs/live-view.md)',
    'foxglove_host': 'interface of the live view (default 127.0.0.1)',
}
#: What `sweep` takes: the flight options but case, seed and feedback, which it varies.
SWEEP_OPTIONS = {
    **{k: v for k, v in CONFIG_OPTIONS.items() if k not in ('case', 'seed', 'feedback')},
    'cases': "cases, 'A,B,C' (default) or a list",
    'seeds': "seeds, '1-5' (default), '1,3,5' or a list of ints",
    'feedback': "feedback observers, one flight each: 'mlnn' (default) or 'mlnn,smo' or a list",
    'engine': "'graph' (default) or 'inprocess'",
    'no_bag': 'True: in-process flights scored from their messages, no bags',
    'scheduler': 'address of an existing Dask scheduler (default: a local cluster on '
                 '127.0.0.1)',
    'workers': 'local cluster size (default: one per core)',
    'shared_out': 'True: workers write run folders into out directly (a shared path)',
    'out': "the sweep's folder (default 'sweep')",
    'quiet': 'True: no progress line',
}


def configure(**options) -> dict:
    """The resolved configuration {section: params} a flight with these options flies
    (what `quad config show` prints): the default (the paper's Tables 1-3), then `config`,
    then `set`, then the other options. Options: `CONFIG_OPTIONS`. ConfigError (a
    QuadError) naming the key for anything invalid."""
    return configure_with(options)


def fly(**options) -> Flight:
    """Fly one flight and return it (`Flight`): `quad fly` as a function.

    Options: `FLY_OPTIONS` (case, seed, duration (s), rate (Hz), observers, feedback,
    config, set, realtime, layout, no_wind, no_noise; engine, out, no_bag, quiet, foxglove).
    The run folder (`out`, default runs/<timestamp>) is `quad fly`'s: score.json, table.md,
    the bag in flight/, the configuration (the graph also writes its logs and graph.json;
    plots are `Flight.plot`'s). ``engine='inprocess'`` flies the graph's classes in this
    process with the graph's numbers; with ``no_bag=True`` it keeps the flight in memory
    (and writes only score.json, table.md and the configuration if `out` is given).
    Raises a QuadError before anything is written for a bad option or configuration; an
    in-process flight that fails leaves no run folder behind."""
    check_options('fly', options, FLY_OPTIONS)
    options = {k: v for k, v in options.items() if v is not None}   # None: the default
    run_keys = ('engine', 'out', 'no_bag', 'quiet', 'foxglove', 'foxglove_host')
    run = {k: options.pop(k) for k in run_keys if k in options}
    return _fly(configure(**options), **run)


def _fly(cfg: dict, engine: str = 'graph', out=None, no_bag: bool = False, quiet: bool = False,
         foxglove=None, foxglove_host: str = '127.0.0.1') -> Flight:
    from .evaluate.sweep import check_engine
    from .runinfo import default_run_folder
    check_engine(engine, not no_bag, cfg)
    if foxglove is not None and engine != 'graph':
        raise ConfigError('--foxglove needs the graph engine (the live view is the '
                          "recorder's)")
    if out is None and not (engine == 'inprocess' and no_bag):
        out = default_run_folder()
    out = Path(out) if out is not None else None
    if engine == 'graph':
        return _fly_graph(cfg, out, quiet, foxglove, foxglove_host)
    from .evaluate.sweep import check_run_folder
    if out is not None:
        check_run_folder(out)
    created = out is not None and not out.exists()
    try:
        return _fly_inprocess(cfg, out, not no_bag)
    except BaseException:
        if created and out.exists():      # nothing half written is left behind
            shutil.rmtree(out, ignore_errors=True)
        raise


def _fly_graph(cfg, out: Path, quiet: bool, foxglove, foxglove_host) -> Flight:
    import json

    from .launch.launcher import launch
    from .record.live_view import listen_address
    address = None
    if foxglove is not None:
        try:
            address = listen_address(foxglove_host, foxglove)
        except OSError as exc:
            raise QuadError(f'--foxglove: cannot listen on {foxglove_host}:{foxglove} '
                            f'({exc}); choose another port (--foxglove PORT)') from None
    result = launch(cfg, out, show_progress=not quiet, foxglove=address)
    score_json = json.loads((out / 'score.json').read_text())
    outcome = result.outcome
    if outcome == 'completed' and score_json['outcome'] != 'completed':
        outcome = score_json['outcome']         # the record is incomplete (recorder lost)
    return _flight_of(out / 'flight', score_json, cfg, folder=out, outcome=outcome,
                      reason=result.reason, launch=result, wall_s=result.wall_s)


def _fly_inprocess(cfg: dict, out, bag: bool) -> Flight:
    from .evaluate.score import write_score_files
    from .evaluate.sweep import fly_run, receive_in_memory, write_inprocess_run_files
    start = time.perf_counter()
    if bag:
        score_json = fly_run(cfg, out, 'inprocess', bag=True)
        return _flight_of(out / 'flight', score_json, cfg, folder=out,
                          wall_s=time.perf_counter() - start)
    received = receive_in_memory(cfg)
    wall = time.perf_counter() - start
    try:
        flight = Flight(received.finish(), folder=out)
    except ScoreError as exc:
        flight = _unscored_flight(cfg, str(exc), out)
    flight.wall_s = wall
    if out is not None:
        write_inprocess_run_files(cfg, out)
        write_score_files(out, flight.score())
    return flight


def _flight_of(bag: Path, score_json: dict, cfg: dict, *, folder, outcome=None, reason='',
               launch=None, wall_s=None) -> Flight:
    """The Flight of a flown run folder: its bag read (the data the scoring just read), or,
    for a bag with nothing to score, an empty flight holding the run's score.json."""
    from .evaluate.flightdata import FlightData
    try:
        flight = Flight(FlightData.load(bag), folder=folder, outcome=outcome, reason=reason,
                        launch=launch)
    except ScoreError:
        flight = _unscored_flight(cfg, None, folder, score_json, outcome, reason, launch)
    flight.wall_s = wall_s
    return flight


def _unscored_flight(cfg, reason, folder, score_json=None, outcome=None, reason_text='',
                     launch=None) -> Flight:
    """A flight that left nothing to score: no rows; its score is the unscored score."""
    from .evaluate.flightdata import FlightData
    from .evaluate.score import unscored_of_run
    data = FlightData.receiving(cfg)
    if score_json is None:
        score_json = unscored_of_run(data.run or {}, reason)
    return Flight(data, folder=folder, outcome=outcome, reason=reason_text, launch=launch,
                  score=score_json)


def load(path) -> Flight:
    """The flight of a run folder (`quad fly`'s, `quad sweep`'s) or of a bag (its folder or
    .mcap file): the same `Flight` `fly` returns. ScoreError (a QuadError) if nothing of a
    flight can be read, saying why; a truncated bag gives what it holds, with
    ``problems`` saying what is missing."""
    from .evaluate.flightdata import FlightData, resolve_bag_path
    path = Path(path)
    if not path.exists():
        raise ScoreError(f'{path}: no such run folder or bag')
    bag = resolve_bag_path(path)
    if bag == path and path.is_dir() and (path / 'score.json').is_file() \
            and not (path / 'metadata.yaml').exists() and not any(path.glob('*.mcap')):
        raise ScoreError(f'{path}: a run folder without a bag (flown with --no-bag): its '
                         'score.json is all it keeps')
    folder = path if bag != path else (
        bag.parent if bag.name == 'flight' and (bag.parent / 'score.json').exists() else None)
    return Flight(FlightData.load(bag), folder=folder)


def parse_window(window):
    """--window 'T0:T1' or a pair (t0, t1) in seconds -> (t0, t1); None -> None;
    ConfigError for anything else."""
    if window is None or window == '':
        return None
    if isinstance(window, str):
        try:
            a, b = window.split(':')
            t0, t1 = float(a), float(b)
        except ValueError:
            raise ConfigError(f'--window expects T0:T1 in seconds, got {window!r}') from None
        if t1 <= t0:
            raise ConfigError(f'--window {window}: T1 must be after T0')
        return t0, t1
    try:
        t0, t1 = (float(w) for w in window)
    except (TypeError, ValueError):
        raise ConfigError(f'window: (t0, t1) in seconds, got {window!r}') from None
    if t1 <= t0:
        raise ConfigError(f'--window {t0:g}:{t1:g}: T1 must be after T0')
    return t0, t1


def score(bags, window=None) -> Scores:
    """The scores of bags, run folders or flights (one or a list): `quad score` as a
    function. Returns `Scores`, a list of score.json dicts (each with 'bag': the path as
    given), and its ``problems`` (bags not scored and warnings); never raises for one bad
    bag. window: (t0, t1) s or 'T0:T1'."""
    from .evaluate.summary import score_bags
    window = parse_window(window)
    items = [bags] if isinstance(bags, (str, Path, Flight)) else list(bags)
    scores, problems = [], []
    for item in items:
        if isinstance(item, Flight):
            row = item.score(window)
            row['bag'] = str(item.bag or item.folder or '(in memory)')
            scores.append(row)
            continue
        got, bad = score_bags([item], window)
        scores += got
        problems += bad
    return Scores(scores, problems)


def parse_pairs(pairs) -> list[tuple[str, str]]:
    """--compare A,B (repeatable): 'A,B', ('A', 'B') or a list of them -> [(A, B), ...];
    ConfigError for anything else."""
    if isinstance(pairs, str) or (isinstance(pairs, tuple) and len(pairs) == 2
                                  and all(isinstance(p, str) for p in pairs)):
        pairs = [pairs]
    out = []
    for pair in pairs:
        text = pair if isinstance(pair, str) else ','.join(map(str, pair))
        names = [name.strip() for name in text.split(',')]
        if len(names) != 2 or not all(names):
            raise ConfigError(f'--compare expects two observer names A,B, got {text!r}')
        if names[0] == names[1]:
            raise ConfigError(f'--compare {text}: an observer compared with itself')
        if tuple(names) in out:
            raise ConfigError(f'--compare {text} given twice')
        out.append(tuple(names))
    return out


def _check_names(pairs, scores) -> None:
    """ConfigError for a name that is in no scored bag's MSE rows."""
    known = sorted({name for score in scores for name in score.get('mse') or {}})
    for pair in pairs:
        for name in pair:
            if name not in known:
                raise ConfigError(f'--compare {",".join(pair)}: no scored bag has observer '
                                  f'{name!r} (observers: {", ".join(known) or "none"})')


def _check_paired_counts(pairs, result) -> None:
    """ConfigError for a pair without 2 paired flights in at least one case."""
    for (a, b), left_out in zip(pairs, result['left_out']):
        n = max((row['n'] for row in result['comparisons']
                 if (row['a'], row['b']) == (a, b)), default=0)
        if n < 2:
            raise ConfigError(f'--compare {a},{b}: at most {n} paired flight(s) in a case '
                              f'({left_out["count"]} left out, without both); a '
                              'paired comparison needs 2 or more flights of a case with both')


def compare(flights, pairs, metric: str = 'mse', window=None) -> Comparison:
    """Paired statistics of observers over flights (docs/statistics.md): `quad score
    --compare A,B` as a function. flights: Scores (a sweep's, `score`'s), Flights, bags,
    run folders, or score.json dicts; pairs: 'A,B', ('A', 'B') or a list of them. Flights
    are paired by case and seed; per case and state: the mean difference of ln MSE with its
    95 % interval, the ratio, wins, Wilcoxon and Holm p. metric 'tracking_rmse': A and B
    are feedback observers, their flights' tracking RMSE compared. ConfigError for an
    unknown observer or too few paired flights, as the command says; a bag that cannot be
    scored is left out and named in the result's ``problems``."""
    from .evaluate.paired import compare_scores
    pairs = parse_pairs(pairs)
    if isinstance(flights, Scores) and window is None:
        scores, problems = list(flights), list(flights.problems)
    else:
        items = [flights] if isinstance(flights, (str, Path, Flight, dict)) else list(flights)
        if window is not None and any(isinstance(item, dict) for item in items):
            raise ConfigError('compare: a window needs flights, bags or run folders, not '
                              'scores already made')
        scored = score([item for item in items if not isinstance(item, dict)], window)
        scores = [item for item in items if isinstance(item, dict)] + list(scored)
        problems = scored.problems
    if metric == 'mse':
        _check_names(pairs, scores)
    try:
        result = compare_scores(scores, pairs, metric=metric)
    except ValueError as exc:
        raise ConfigError(f'--compare: {exc}') from None
    _check_paired_counts(pairs, result)
    return Comparison(result, problems)


class Sweep(Scores):
    """A sweep's flights (`sweep`): Scores (each score with 'bag': its run name, CASE-SEED-
    FEEDBACK, a folder under ``out``), and ``failures`` [{name, error}], ``out``, ``wall_s``,
    ``sim_s`` (s), ``summary()`` (what OUT/summary.json holds)."""

    def __init__(self, scores, out: Path, failures, wall_s: float, sim_s: float,
                 summary: dict):
        super().__init__(scores)
        self.out, self.failures = out, failures
        self.wall_s, self.sim_s = wall_s, sim_s
        self._summary = summary

    def summary(self) -> dict:
        import copy
        return copy.deepcopy(self._summary)

    def flight(self, name: str) -> Flight:
        """`load` of one of its run folders (a sweep with bags)."""
        return load(self.out / name)


def sweep(**options) -> Sweep:
    """Many flights, every case x seed x feedback observer, on Dask: `quad sweep` as a
    function. Options: `SWEEP_OPTIONS` (cases, seeds, feedback, engine, no_bag, out,
    scheduler, workers, shared_out, quiet, and the flight options but case and seed). Writes
    OUT/<case>-<seed>-<feedback>/ run folders, OUT/summary.json and OUT/table.md; returns
    `Sweep`. A failed flight is a failure entry, never the end of the others."""
    import os
    import sys

    from .evaluate.sweep import make_jobs, run_sweep, write_summary
    check_options('sweep', options, SWEEP_OPTIONS)
    options = {k: v for k, v in options.items() if v is not None}   # None: the default
    plan = {key: options.pop(key, default) for key, default in (
        ('cases', 'A,B,C'), ('seeds', '1-5'), ('feedback', 'mlnn'), ('engine', 'graph'),
        ('no_bag', False), ('out', 'sweep'), ('shared_out', False))}
    scheduler = options.pop('scheduler', None)
    workers = options.pop('workers', None) or os.cpu_count() or 1
    quiet = options.pop('quiet', False)
    jobs = make_jobs(**plan, **options)
    out = Path(plan['out'])
    if not quiet:
        print(f"quad sweep: {len(jobs)} flights ({plan['engine']} engine) on "
              f'{scheduler or f"a local cluster of {workers} workers (127.0.0.1)"} -> {out}',
              file=sys.stderr)
    result = run_sweep(jobs, out, scheduler, workers, show_progress=not quiet)
    summary = write_summary(out, result)
    return Sweep([dict(r['score'], bag=r['name']) for r in result['results']], out,
                 result['failures'], result['wall_s'], result['sim_s'], summary)


def _keyword_signature(options: dict):
    """The keyword-only signature of a function taking **options (help(), a notebook's
    completion): every option, default None."""
    import inspect
    return inspect.Signature([inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY,
                                                default=None) for name in options])


configure.__signature__ = _keyword_signature(CONFIG_OPTIONS)
fly.__signature__ = _keyword_signature(FLY_OPTIONS)
sweep.__signature__ = _keyword_signature(SWEEP_OPTIONS)
