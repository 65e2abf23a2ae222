"""`quad tune NAME`: a budgeted hyper-parameter search for one observer (docs/tuning.md).

    ros2_ws/run quad tune NAME [--trials 40] [--seed 0] [--cases A,B,C]
        [--tuning-seeds 2000001-2000003] [--duration 20] [--closed-loop] [--batch 4]
        [--workers N | --scheduler ADDRESS] [--config FILE] [--set KEY=VALUE] [--out FILE]

- The space is the observer class's own declaration (`search_space`, quad_observers.search).
- Optuna's TPE sampler, seeded, with ask-and-tell: each batch of `batch` trials is asked at
  once, its flights run as tasks on the sweep's Dask engine (evaluate/sweep.py: a
  LocalCluster on 127.0.0.1, or `--scheduler`), and the trials are told in trial order. The
  batch size is fixed, not the worker count, so 1 and 2 workers give the same trials.
  Trial 0 is the configured setting (when it is a point of the space), so the search
  reports the default's value and never returns worse.
- Trial flights are in-process flights scored in memory (no bag), on seeds of the reserved
  tuning range (quad_bringup.config.TUNING_SEEDS), never a run seed.
- Objective, open loop (default): the mean over the cases and tuning seeds of the sum over
  the six measured states of log MSE of NAME's estimates. Every candidate sees the same
  flights: one fixed feedback observer flies them at its configured setting (the EKF; a
  second EKF instance, `ekf_feed`, when NAME is the EKF). `--closed-loop`: NAME feeds the
  controller; the objective is the mean 3D tracking RMSE (m), a flight that did not complete
  (diverged or aborted) counting DIVERGED_RMSE_M.
- Neural observers: their offline weights depend on settings the search moves (the
  class's `weights_depend_on`, e.g. the poles that shape the training inputs). Trials reuse
  the configured weights, accepted explicitly (`weights_mismatch: accept`); retraining
  inside every trial would cost a `quad train` per trial. After the search, `retrain_best`
  trains weights at the best setting (`quad train`'s recipe, the one variant the observer
  runs), scores the best trial's flights again with them and records both values, so the
  record measures what the reuse cost; the overlay then names the retrained file.
Outputs (`write_outputs`): the overlay FILE that `quad fly --config FILE` accepts, and beside
it FILE's stem + `.trials.csv` (every trial), `.tune.json` (the whole record: space,
objective, flights, best value per trial count), `.history.png`, and for a retrained
neural observer `.weights.json` (named in the overlay relative to it).
"""
from __future__ import annotations

import copy
import csv
import io
import json
import math
import sys
import time
from pathlib import Path

import yaml

from ..config import ConfigError, TUNING_SEEDS, check_seed, resolve
from .summary import STATES
from .sweep import dask_client, score_in_memory

DEFAULT_TUNING_SEEDS = '2000001-2000003'
DEFAULT_BATCH = 4
#: The open-loop value of a flight without a finite estimate of NAME for every state: as if
#: every MSE were 1e4.
FAILED_LOG_MSE_SUM = 6 * math.log(1e4)
#: The closed-loop value (m) of a flight that did not complete.
DIVERGED_RMSE_M = 100.0
#: The fixed feedback of open-loop tuning, and its separate instance when the EKF is tuned.
OPEN_LOOP_FEEDBACK = 'ekf'
FEEDBACK_TWIN = 'ekf_feed'


class TuneSetup:
    """What one search evaluates: NAME's class and space, and the flights of every trial."""

    def __init__(self, name: str, cases, tuning_seeds, duration_s: float,
                 closed_loop: bool = False, config: str | None = None, sets=()):
        from quad_observers.registry import load_class
        from quad_observers.search import SearchSpaceError, dimensions, search_space_of
        self.name = name
        self.closed_loop = bool(closed_loop)
        self.cases = list(cases)
        self.seeds = [check_seed(s, TUNING_SEEDS, '--tuning-seeds') for s in tuning_seeds]
        self.duration_s = float(duration_s)
        base = resolve(config, sets)
        if name not in base or not isinstance(base[name], dict):
            raise ConfigError(f'unknown observer {name!r}: no configuration section {name!r} '
                              f'(built-in: mlnn, shlnn, ekf, smo; a user class needs '
                              f'--set run.observer_classes.{name}=MODULE:CLASS and its section)')
        if name == 'truth':
            raise ConfigError('the truth oracle is not an observer to tune')
        self.class_spec = base['run']['observer_classes'].get(name, name)
        try:
            self.space = search_space_of(load_class(self.class_spec))
            self.dimensions = dimensions(self.space)
        except SearchSpaceError as exc:
            raise ConfigError(f'quad tune {name}: {exc}') from None
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        if self.closed_loop:
            self.feedback, extra = name, []
        elif name == OPEN_LOOP_FEEDBACK:
            self.feedback, extra = FEEDBACK_TWIN, [FEEDBACK_TWIN]
        else:
            self.feedback, extra = OPEN_LOOP_FEEDBACK, [OPEN_LOOP_FEEDBACK]
        self.section = copy.deepcopy(base[name])
        self.config, self.sets = config, list(sets)
        self._differences: dict = {}       # overlay -> moved_weight_settings
        flight_sets = list(sets) + [f'run.observers=[{",".join([name] + extra)}]',
                                    f'controller.feedback={self.feedback}',
                                    'run.truth_oracle=false']
        if self.feedback == FEEDBACK_TWIN:
            flight_sets.append(f'run.observer_classes.{FEEDBACK_TWIN}='
                               'quad_observers.ekf:ExtendedKalmanFilter')
        # the feedback EKF twin at the EKF's configured setting, a section of its own
        twin = ({FEEDBACK_TWIN: copy.deepcopy(base[OPEN_LOOP_FEEDBACK])}
                if self.feedback == FEEDBACK_TWIN else None)
        self.flights = []
        for case in self.cases:
            for seed in self.seeds:
                try:
                    cfg = resolve(config, flight_sets, base=twin, case=case,
                                  duration_s=self.duration_s)
                except ConfigError as exc:
                    raise ConfigError(f'quad tune {name}: case {case}: {exc}') from None
                cfg['run']['seed'] = seed       # the tuning range (resolve refuses it as a run seed)
                self.flights.append(cfg)

    def trial_config(self, flight: dict, point: dict, weights: str | None = None) -> dict:
        """One flight's configuration with NAME's section set to the point: with its
        configured weights, accepted where the point moves what they depend on (module
        docstring), or with `weights`, a file trained at the point."""
        cfg = copy.deepcopy(flight)
        overlay = self.overlay(point)
        cfg[self.name].update(overlay)
        if weights is not None:
            cfg[self.name].update(weights=str(weights), weights_sha256='')
        elif self.moved_weight_settings(overlay):
            cfg[self.name]['weights_mismatch'] = 'accept'
        return cfg

    def moved_weight_settings(self, overlay: dict) -> list[str]:
        """Where NAME's configured weights were trained at other settings than NAME's section
        with the overlay asks for (the class's `weights_differences`; none for an observer
        without offline weights, or one configured without a weights file)."""
        from quad_observers.registry import load_class, observer_config
        differences = getattr(load_class(self.class_spec), 'weights_differences', None)
        if differences is None:
            return []
        key = json.dumps(overlay, sort_keys=True)
        if key not in self._differences:
            cfg = copy.deepcopy(self.flights[0])
            cfg[self.name].update(copy.deepcopy(overlay))
            self._differences[key] = differences(observer_config(cfg, self.name))
        return self._differences[key]

    def overlay(self, point: dict) -> dict:
        """NAME's section keys the point sets."""
        from quad_observers.search import section_overlay
        return section_overlay(self.space, point, self.section)

    def default_point(self) -> dict | None:
        from quad_observers.search import defaults_point
        return defaults_point(self.space, self.section)

    def objective_text(self) -> str:
        if self.closed_loop:
            return (f'mean over flights of the 3D tracking RMSE (m), {self.name} feeding the '
                    f'controller; a flight that did not complete counts {DIVERGED_RMSE_M:g} m')
        return (f'mean over flights of the sum over {", ".join(STATES)} of ln MSE of '
                f'{self.name}; flights flown by {self.feedback} at its configured setting')


def flight_value(score: dict, name: str, closed_loop: bool) -> float:
    """One flight's contribution to the objective (module docstring)."""
    if closed_loop:
        if score.get('outcome') != 'completed':
            return DIVERGED_RMSE_M
        tr = score.get('tracking_rmse') or {}
        try:
            value = math.sqrt(tr['x'] ** 2 + tr['y'] ** 2 + tr['z'] ** 2)
        except (KeyError, TypeError):
            return DIVERGED_RMSE_M
        return value if math.isfinite(value) else DIVERGED_RMSE_M
    row = (score.get('mse') or {}).get(name) or {}
    values = [row.get(state) for state in STATES]
    if not all(isinstance(v, (int, float)) and math.isfinite(v) and v > 0 for v in values):
        return FAILED_LOG_MSE_SUM
    return float(sum(math.log(v) for v in values))


def trial_task(job: dict) -> dict:
    """Runs on a worker: one trial flight, scored in memory. Never raises: a failed flight
    is the worst value, its error kept."""
    cfg = job['config']
    start = time.perf_counter()
    try:
        score = score_in_memory(cfg)
    except Exception as exc:  # noqa: BLE001 - one failed flight is a bad trial, not the end
        return {'trial': job['trial'], 'case': cfg['run']['case'], 'seed': cfg['run']['seed'],
                'outcome': 'failed', 'error': f'{type(exc).__name__}: {exc}',
                'value': DIVERGED_RMSE_M if job['closed_loop'] else FAILED_LOG_MSE_SUM,
                'wall_s': time.perf_counter() - start}
    return {'trial': job['trial'], 'case': score['case'], 'seed': score['seed'],
            'outcome': score['outcome'],
            'value': flight_value(score, job['name'], job['closed_loop']),
            'wall_s': time.perf_counter() - start}


def run_tune(setup: TuneSetup, trials: int, seed: int, workers: int = 1,
             scheduler: str | None = None, batch: int = DEFAULT_BATCH,
             show_progress: bool = True) -> dict:
    """The search (module docstring); returns the record write_outputs writes."""
    import optuna
    from optuna.distributions import FloatDistribution
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError(f'--trials must be a positive integer, got {trials!r}')
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ConfigError(f'--batch must be a positive integer, got {batch!r}')
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    distributions = {d.name: FloatDistribution(d.low, d.high, log=d.log)
                     for d in setup.dimensions}
    study = optuna.create_study(direction='minimize',
                                sampler=optuna.samplers.TPESampler(seed=int(seed)))
    default = setup.default_point()
    if default is not None:
        study.enqueue_trial(default)
    history = []
    started = time.perf_counter()
    with dask_client(scheduler, workers) as client:
        for first in range(0, trials, batch):
            asked = [study.ask(distributions) for _ in range(min(batch, trials - first))]
            jobs = [{'trial': t.number, 'name': setup.name, 'closed_loop': setup.closed_loop,
                     'config': setup.trial_config(flight, t.params)}
                    for t in asked for flight in setup.flights]
            results = client.gather(client.map(trial_task, jobs, pure=False))
            for t in asked:                                    # told in trial order
                flights = [r for r in results if r['trial'] == t.number]
                value = float(sum(r['value'] for r in flights) / len(flights))
                study.tell(t, value)
                history.append({'trial': t.number, 'params': dict(t.params), 'value': value,
                                'flights': flights})
            if show_progress:
                best = min(history, key=lambda h: (h['value'], h['trial']))
                print(f'\rquad tune {setup.name}: {len(history)}/{trials} trials, best '
                      f'{best["value"]:.4g} (trial {best["trial"]}), '
                      f'{time.perf_counter() - started:.0f} s', end='', file=sys.stderr,
                      flush=True)
    if show_progress:
        print(file=sys.stderr)
    wall = time.perf_counter() - started
    best = min(history, key=lambda h: (h['value'], h['trial']))
    running, best_by_trials = math.inf, []
    for entry in history:
        running = min(running, entry['value'])
        best_by_trials.append(running)
    return {
        'observer': setup.name, 'class': setup.class_spec,
        'dimensions': [{'name': d.name, 'low': d.low, 'high': d.high, 'log': d.log,
                        'key': d.key, 'elements': list(d.indices) if d.indices else None}
                       for d in setup.dimensions],
        'objective': setup.objective_text(), 'closed_loop': setup.closed_loop,
        'feedback': setup.feedback, 'cases': setup.cases, 'tuning_seeds': setup.seeds,
        'duration_s': setup.duration_s, 'trials': trials, 'batch': batch, 'seed': int(seed),
        'sampler': f'optuna {optuna.__version__} TPESampler(seed={int(seed)})',
        'workers': None if scheduler else workers, 'scheduler': scheduler,
        'wall_s': wall, 'flights_per_trial': len(setup.flights),
        'default': ({'params': default, 'value': history[0]['value']}
                    if default is not None else None),
        'best': {'trial': best['trial'], 'params': best['params'], 'value': best['value'],
                 'overlay': setup.overlay(best['params'])},
        'best_by_trials': best_by_trials, 'history': history,
    }


def retrain_best(setup: TuneSetup, record: dict, out, workers: int = 1,
                 scheduler: str | None = None, log=print, small: bool = False) -> dict | None:
    """Train weights at the best setting and score the best trial's flights with them
    (module docstring); adds record['best']['retrained'] and the weights file's name to the
    overlay. None when the best point moves nothing the weights depend on. `small`: the
    quick recipe (training.small), for tests."""
    from quad_observers.registry import load_class
    from ..config import resolve
    from ..engine.train import train_at_setting
    best = record['best']
    moved = setup.moved_weight_settings(best['overlay'])
    if not moved:
        return None
    cfg = resolve(setup.config, setup.sets, pin_weights=False)
    weights = side_files(Path(out))['weights']
    started = time.perf_counter()
    sha = train_at_setting(cfg, load_class(setup.class_spec).kind,
                           dict(cfg[setup.name], **copy.deepcopy(best['overlay'])), weights, log,
                           small=small)
    trained_s = time.perf_counter() - started
    point = history_params(record, best['trial'])
    jobs = [{'trial': best['trial'], 'name': setup.name, 'closed_loop': setup.closed_loop,
             'config': setup.trial_config(flight, point, weights=weights.resolve())}
            for flight in setup.flights]
    with dask_client(scheduler, workers) as client:
        flights = client.gather(client.map(trial_task, jobs, pure=False))
    value = float(sum(f['value'] for f in flights) / len(flights))
    doc = json.loads(weights.read_text())
    (entry,) = doc['networks'].values()
    best['retrained'] = {'weights': weights.name, 'sha256': sha, 'moved': moved,
                         'value': value, 'reused_value': best['value'],
                         'training_wall_s': trained_s, 'flights': flights,
                         'validation_r2': entry['fit']['validation_r2']}
    best['overlay'] = dict(best['overlay'], weights=weights.name)
    return best['retrained']


def history_params(record: dict, trial: int) -> dict:
    (entry,) = [h for h in record['history'] if h['trial'] == trial]
    return entry['params']


def overlay_text(record: dict) -> str:
    """The overlay file: NAME's tuned keys (and a user class's registration), in the
    parameter-file format `quad fly --config FILE` reads."""
    name = record['observer']
    doc = {}
    if record['class'] != name:
        doc['run'] = {'ros__parameters': {'observer_classes': {name: record['class']}}}
    doc[name] = {'ros__parameters': record['best']['overlay']}
    default = record['default']
    head = [f'# quad tune {name}: trial {record["best"]["trial"]} of {record["trials"]}, '
            f'objective {record["best"]["value"]:.6g}'
            + (f' (configured setting: {default["value"]:.6g})' if default else ''),
            f'# objective: {record["objective"]}',
            f'# cases {",".join(record["cases"])}, tuning seeds {record["tuning_seeds"]}, '
            f'{record["duration_s"]:g} s flights, {record["sampler"]}, batches of '
            f'{record["batch"]}']
    retrained = record['best'].get('retrained')
    if retrained:
        moved = ', '.join(text.split()[0] for text in retrained['moved'])
        head.append(f'# weights retrained at this setting ({moved}): '
                    f'objective {retrained["value"]:.6g} with them, {retrained["reused_value"]:.6g} '
                    'with the configured weights reused')
    return '\n'.join(head) + '\n' + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def trials_csv(record: dict) -> str:
    names = [d['name'] for d in record['dimensions']]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator='\n')
    writer.writerow(['trial', 'value', 'best_so_far', *names, 'outcomes'])
    for entry, best in zip(record['history'], record['best_by_trials']):
        outcomes = ';'.join(f"{f['case']}-{f['seed']}:{f['outcome']}" for f in entry['flights'])
        writer.writerow([entry['trial'], repr(entry['value']), repr(best),
                         *(repr(entry['params'][n]) for n in names), outcomes])
    return out.getvalue()


def history_plot(record: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    trials = [h['trial'] for h in record['history']]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(trials, [h['value'] for h in record['history']], 'o', ms=4, label='trial')
    ax.step(trials, record['best_by_trials'], where='post', label='best so far')
    if record['default']:
        ax.axhline(record['default']['value'], ls='--', color='grey',
                   label='configured setting')
    ax.set_xlabel('trial')
    ax.set_ylabel('objective (lower is better)')
    ax.set_title(f'quad tune {record["observer"]}'
                 + (' (closed loop)' if record['closed_loop'] else ''))
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def side_files(out: Path) -> dict:
    stem = out.with_suffix('')
    return {'trials': Path(f'{stem}.trials.csv'), 'record': Path(f'{stem}.tune.json'),
            'plot': Path(f'{stem}.history.png'), 'weights': Path(f'{stem}.weights.json')}


def write_outputs(record: dict, out) -> dict:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    files = side_files(out)
    out.write_text(overlay_text(record))
    files['trials'].write_text(trials_csv(record))
    files['record'].write_text(json.dumps(record, indent=1, sort_keys=True) + '\n')
    history_plot(record, files['plot'])
    if not record['best'].get('retrained'):
        files.pop('weights')
    return dict(files, overlay=out)

