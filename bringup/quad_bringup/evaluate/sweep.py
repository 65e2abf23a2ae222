"""`quad sweep`: many flights (cases x seeds x feedback observer) on Dask, one summary.

Each flight is one Dask task: the node graph (`--engine graph`: the launcher, with its own
ROS_DOMAIN_ID leased per host) or the in-process engine (`--engine inprocess`: the same
core classes in the graph's order, every value through the graph's message conversions,
the same bag format). By default a LocalCluster on this machine (scheduler and workers on
127.0.0.1, one single-threaded worker process per core); `--scheduler ADDRESS` uses an
existing cluster. Workers fly into a private temporary folder and return the run folder's
files, which the client writes to `OUT/<case>-<seed>-<feedback>/`; with `--shared-out` the
workers write there directly (OUT must then be a path every worker sees).

`--no-bag` (in-process engine only; the study's default): each flight is scored from its
messages as the engine sends them (`flightdata.FlightData.receiving`), the score its bag would
get, and no bag is written or shipped (a 100 s all-observer bag is about 116 MB); the run
folder keeps score.json, table.md and the configuration.
"""
from __future__ import annotations

import contextlib
import copy
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from ..config import ConfigError, to_parameter_file
from ..errors import RunFolderExists


ENGINES = ('graph', 'inprocess')


def check_engine(engine: str, bag: bool, cfg: dict | None = None) -> None:
    """ConfigError unless `engine` can fly `cfg` as asked: the graph records its bag (no
    --no-bag); the in-process engine steps lockstep (not run.mode realtime) and injects no
    faults (run.faults is the graph's: docs/protocol.md "Injected faults")."""
    if engine not in ENGINES:
        raise ConfigError(f'--engine must be graph or inprocess, got {engine!r}')
    if not bag and engine != 'inprocess':
        raise ConfigError('--no-bag needs --engine inprocess (the graph records its bag)')
    if engine == 'inprocess' and cfg is not None:
        if cfg['run']['mode'] != 'lockstep':
            raise ConfigError('--engine inprocess flies lockstep only: --realtime (run.mode '
                              'realtime) needs the graph')
        if cfg['run'].get('faults'):
            raise ConfigError('--engine inprocess injects no faults: run.faults needs the '
                              'graph (docs/protocol.md "Injected faults")')


def run_folder_name(case: str, seed: int, feedback: str) -> str:
    return f'{case}-{seed}-{feedback}'


def write_inprocess_run_files(cfg: dict, out_dir: Path) -> None:
    """config.json, config.yaml and run_metadata.json of an in-process flight's run folder
    (the files of `quad fly`'s run folder that describe the flight)."""
    from ..runinfo import run_metadata
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / 'config.json').write_text(json.dumps(cfg, indent=1, sort_keys=True))
    (out_dir / 'config.yaml').write_text(to_parameter_file(cfg))
    (out_dir / 'run_metadata.json').write_text(
        json.dumps(run_metadata(cfg), indent=1, sort_keys=True))


def check_run_folder(out_dir: Path) -> None:
    """RunFolderExists if out_dir already holds anything."""
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise RunFolderExists(f'{out_dir} exists already: choose a new --out')


def fly_run(cfg: dict, out_dir, engine: str, bag: bool = True) -> dict:
    """One flight into a run folder (the layout of `quad fly`); returns its score.
    bag=False (in-process engine only): scored from the flight's messages, no bag."""
    out_dir = Path(out_dir)
    check_run_folder(out_dir)
    check_engine(engine, bag, cfg)
    if engine == 'graph':
        # Its own process: the launcher's signal handling and its children's parent-death
        # signal need a main thread (a Dask task runs in a worker thread).
        out_dir.mkdir(parents=True, exist_ok=True)
        config_file = out_dir / 'sweep-config.yaml'
        config_file.write_text(to_parameter_file(cfg))
        proc = subprocess.run([sys.executable, '-m', 'quad_bringup.cli', 'fly', '--quiet',
                               '--config', str(config_file), '--out', str(out_dir)],
                              capture_output=True, text=True)
        config_file.unlink()
        if proc.returncode not in (0, 3, 4) or not (out_dir / 'score.json').exists():
            raise RuntimeError(f'flight exited {proc.returncode}: {proc.stderr[-2000:]}')
    else:
        from ..engine.inprocess import fly
        from .score import write_run_scores, write_score_files
        write_inprocess_run_files(cfg, out_dir)
        if bag:
            fly(copy.deepcopy(cfg), out_dir / 'flight')
            write_run_scores(out_dir, out_dir / 'flight')
        else:
            write_score_files(out_dir, score_in_memory(cfg))
    return json.loads((out_dir / 'score.json').read_text())


def receive_in_memory(cfg: dict):
    """One in-process flight on the lean path (no CDR: quad_msgs_py.round_trip), received as
    it is sent: its FlightData, to be finished. Nothing is written."""
    from ..engine.inprocess import fly
    from .flightdata import FlightData
    received = FlightData.receiving(cfg)
    fly(copy.deepcopy(cfg), on_message=received.add_message, on_values=received.add_values)
    return received


def score_in_memory(cfg: dict) -> dict:
    """One in-process flight on the lean path, scored from its values as they are sent
    (the score its bag would get, bit for bit), nothing written: `--no-bag` flights,
    `quad study`'s and `quad tune`'s."""
    from .score import score_received
    return score_received(receive_in_memory(cfg))


def sweep_task(job: dict) -> dict:
    """Runs on a worker: one flight; returns its score and (unless shared) its files."""
    cfg = job['config']
    start = time.perf_counter()
    if job.get('shared_dir'):
        target = Path(job['shared_dir']) / job['name']
        score = fly_run(cfg, target, job['engine'], job.get('bag', True))
        files = None
    else:
        with tempfile.TemporaryDirectory(prefix='quad-sweep-') as tmp:
            target = Path(tmp) / job['name']
            score = fly_run(cfg, target, job['engine'], job.get('bag', True))
            files = {str(p.relative_to(target)): p.read_bytes()
                     for p in sorted(target.rglob('*')) if p.is_file()}
    return {'name': job['name'], 'score': score, 'files': files,
            'wall_s': time.perf_counter() - start, 'sim_s': score['steps'] / cfg['run']['rate_hz']}


def parse_seeds(text: str) -> list[int]:
    """`--seeds` of `quad sweep` and `quad study`: comma-separated seeds and inclusive
    ranges, e.g. '1-5', '1,3,5', '1-3,7' -> [1, 2, 3, 7]; ConfigError (saying what is
    wrong) for anything else: not a whole number, a range from high to low, a seed twice,
    no seed at all."""
    seeds = []
    for part in str(text).split(','):
        part = part.strip()
        if not part:
            continue
        first, dash, last = part.partition('-')
        try:
            low = int(first)
            high = int(last) if dash else low
        except ValueError:
            raise ConfigError(f'--seeds expects e.g. 1-20 or 1,3,5, got {text!r} '
                              f'({part!r} is neither a seed nor a range a-b)') from None
        if high < low:
            raise ConfigError(f'--seeds: range {part!r} runs from high to low in {text!r}')
        seeds.extend(range(low, high + 1))
    if not seeds:
        raise ConfigError(f'--seeds: no seeds in {text!r}')
    repeated = sorted(s for s, n in Counter(seeds).items() if n > 1)
    if repeated:
        raise ConfigError(f'--seeds: {", ".join(map(str, repeated))} given twice in {text!r}')
    return seeds


def make_jobs(*, cases, seeds, feedback, engine: str = 'graph', no_bag: bool = False,
              out='sweep', shared_out: bool = False, **config_options) -> list[dict]:
    """The flights of a sweep, one job each ({name, config, engine, bag, shared_dir}):
    every case x seed x feedback observer, configured by quad_bringup.config.options.configure_with from
    config_options (the options of `quad fly` but case, seed and feedback) and its own case,
    seed and feedback. cases, feedback: comma-separated text or a list; seeds: `parse_seeds`
    text or a list of ints."""
    from ..config.options import configure_with, names_of
    bag = not no_bag
    check_engine(engine, bag)
    jobs = []
    seed_list = parse_seeds(seeds) if isinstance(seeds, str) else list(seeds)
    if not seed_list:
        raise ConfigError('--seeds: no seeds')
    for case in names_of(cases, 'cases'):
        for seed in seed_list:
            for observer in names_of(feedback, 'feedback'):
                cfg = configure_with({**config_options, 'case': case, 'seed': seed,
                                      'feedback': observer})
                check_engine(engine, bag, cfg)
                jobs.append({'name': run_folder_name(case, seed, observer), 'config': cfg,
                             'engine': engine, 'bag': bag,
                             'shared_dir': str(Path(out).resolve()) if shared_out else None})
    return jobs


@contextlib.contextmanager
def dask_client(scheduler: str | None, workers: int):
    """A Dask client of the cluster at `scheduler`, or of a LocalCluster on 127.0.0.1 (one
    single-threaded worker process per `workers`, no dashboards), closed afterwards."""
    from distributed import Client, LocalCluster
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host='127.0.0.1', dashboard_address=None,
                               worker_dashboard_address=None)
        client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(jobs: list[dict], out: Path, scheduler: str | None, workers: int,
              show_progress: bool = True, label: str = 'quad sweep') -> dict:
    """Flies the jobs ({name, config, engine, bag, shared_dir}: one flight each) as Dask
    tasks (a LocalCluster on 127.0.0.1 unless `scheduler`), writes each run folder to
    OUT/<name>/; returns {results (by name), failures, wall_s, sim_s}. A failed flight is
    a failure entry, never the end of the others."""
    from distributed import as_completed
    out.mkdir(parents=True, exist_ok=True)
    results, failures = [], []
    started = time.perf_counter()
    with dask_client(scheduler, workers) as client:
        futures = client.map(sweep_task, jobs, pure=False, key=[f'flight-{j["name"]}'
                                                                 for j in jobs])
        names = {f.key: j['name'] for f, j in zip(futures, jobs)}
        for i, future in enumerate(as_completed(futures), start=1):
            try:
                result = future.result()
            except Exception as exc:  # noqa: BLE001 - one failed flight does not stop a sweep
                failures.append({'name': names[future.key], 'error': f'{type(exc).__name__}: {exc}'})
            else:
                if result['files'] is not None:
                    target = out / result['name']
                    if target.exists():
                        shutil.rmtree(target)
                    for rel, data in result['files'].items():
                        path = target / rel
                        path.parent.mkdir(parents=True, exist_ok=True)
                        path.write_bytes(data)
                result.pop('files')
                results.append(result)
            if show_progress:
                print(f'\r{label}: {i}/{len(jobs)} flights, {len(failures)} failed, '
                      f'{time.perf_counter() - started:.0f} s', end='', file=sys.stderr,
                      flush=True)
        if show_progress:
            print(file=sys.stderr)
    wall = time.perf_counter() - started
    return {'results': sorted(results, key=lambda r: r['name']), 'failures': failures,
            'wall_s': wall, 'sim_s': sum(r['sim_s'] for r in results)}


def write_summary(out: Path, sweep: dict) -> dict:
    from .summary import format_summary_table, summarise
    scores = [dict(r['score'], bag=r['name']) for r in sweep['results']]
    summary = summarise(scores)
    summary['runs'] = {r['name']: r['score']['outcome'] for r in sweep['results']}
    summary['failures'] = sweep['failures']
    summary['throughput'] = {'sim_s': sweep['sim_s'], 'wall_s': sweep['wall_s'],
                             'sim_s_per_wall_s': sweep['sim_s'] / sweep['wall_s']
                             if sweep['wall_s'] else None}
    (out / 'summary.json').write_text(json.dumps(summary, indent=1, sort_keys=True) + '\n')
    (out / 'table.md').write_text(format_summary_table(summary))
    return summary


def report_failures(label: str, doc: dict, out) -> int:
    """The studies' last words on stderr (flights, failures, wall time, where) and their exit
    code: 1 if a flight failed, else 0. `doc` has flight_count, failures and wall_s."""
    print(f"{label}: {doc['flight_count']} flights, {len(doc['failures'])} failed, "
          f"{doc['wall_s']:.0f} s -> {out}", file=sys.stderr)
    for failure in doc['failures']:
        print(f"  failed: {failure['name']}: {failure['error']}", file=sys.stderr)
    return 1 if doc['failures'] else 0
