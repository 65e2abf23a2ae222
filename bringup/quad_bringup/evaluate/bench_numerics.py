"""`quad bench` sections `costs` and `inprocess` (issue 23): the compiled numerics and the
in-process engine, each beside what it is measured against in the same invocation.

`costs`: microseconds per step of each numeric core (plant, controller, every built-in
observer) on the inputs of one recorded in-process flight, compiled (quad_msgs_py.jit) and
the same source run uncompiled (NUMBA_DISABLE_JIT=1, in a child process), with the goal of
10 us per step. `inprocess`: the engine's real-time factor, SMO alone and all four
observers, with the bag written (the CDR path), scored in memory from the serialized
messages, and on the lean path (no CDR: quad_msgs_py.round_trip, what `quad sweep --no-bag`,
`quad study` and `quad tune` fly), then lean sweeps of 50 s flights on one and two Dask
workers, and the projection of the tuned study's 540 flights from one case and seed of it
flown here and the sweeps' two-worker scaling.
Nothing here is asserted; tests never assert speed.
"""
from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..config import resolve

#: The study the projection is for: `quad study --tuned docs/tuned/ --seeds 101-120
#: --duration 50` (docs/study-tuned.md): 540 flights of 50 s.
STUDY_FLIGHTS, STUDY_DURATION_S = 540, 50.0
CORES = ('plant', 'controller', 'ekf', 'mlnn', 'shlnn', 'smo')


def recorded_inputs(cfg: dict, seconds: float):
    """One in-process flight of `seconds` (SMO feeding), whose inputs the costs replay."""
    from ..engine.inprocess import fly
    flight_cfg = copy.deepcopy(cfg)
    flight_cfg['run'].update(duration_s=seconds, observers=['smo'], truth_oracle=False)
    flight_cfg['controller']['feedback'] = 'smo'
    return flight_cfg, fly(flight_cfg)


def core_costs(cfg: dict, seconds: float) -> dict:
    """Microseconds per step of each core (CORES), replayed on one recorded flight: the
    plant on its rotor commands, the controller on the SMO's estimates, each observer on
    y_k and u_{k-1}; the numerics alone (the classes' step, no messages), best of three."""
    from quad_observers.registry import load_class, observer_config
    from quad_plant.mixing import mix
    from quad_plant.params import initial_rotor_speeds, vehicle_params
    from quad_plant.plant import Plant
    from quad_smc.controller import SlidingModeController, controller_model

    flight_cfg, record = recorded_inputs(cfg, seconds)
    rate = float(cfg['run']['rate_hz'])
    dt = 1.0 / rate
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    commands = list(record.rotor_cmd[:-1])
    estimates = list(record.estimates['smo'])
    inputs = list(zip(record.measurement, [hover] + list(record.control[:-1])))

    def plant_run():
        plant = Plant(flight_cfg)
        plant.reset(initial_rotor_speeds(flight_cfg))
        t0 = time.perf_counter()
        for cmd in commands:
            plant.step(cmd)
        return (time.perf_counter() - t0) / len(commands)

    def controller_run():
        controller = SlidingModeController(flight_cfg['controller'],
                                           controller_model(flight_cfg), dt)
        t0 = time.perf_counter()
        for k, x_hat in enumerate(estimates):
            controller.step(k / rate, x_hat)
        return (time.perf_counter() - t0) / len(estimates)

    def observer_run(name):
        def run():
            observer = load_class(name)(observer_config(cfg, name), dt)
            observer.reset(record.measurement[0], hover)
            t0 = time.perf_counter()
            for y, u in inputs:
                observer.step(y, u, dt)
            return (time.perf_counter() - t0) / len(inputs)
        return run

    runs = {'plant': plant_run, 'controller': controller_run}
    runs.update({name: observer_run(name) for name in CORES if name not in runs})
    return {name: min(run() for _ in range(3)) * 1e6 for name, run in runs.items()}


def uncompiled_core_costs(seconds: float) -> dict:
    """core_costs with NUMBA_DISABLE_JIT=1 (the kernels' source run as Python), in a child
    process: the baseline the compiled kernels are measured against."""
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    code = ('import json, sys\nfrom quad_bringup.config import resolve\n'
            'from quad_bringup.evaluate.bench_numerics import core_costs\n'
            f'print(json.dumps(core_costs(resolve(None, []), {seconds!r})))\n')
    proc = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                          text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def costs_section(rows, goals, summary, seconds: float, rate: float) -> None:
    compiled = core_costs(resolve(None, []), seconds)
    uncompiled = uncompiled_core_costs(min(seconds, 2.0))
    for name in CORES:
        us = compiled[name]
        rows.append((f'core cost: {name}, us per step (compiled)', us,
                     f'{uncompiled[name] / us:.1f} x faster than the same source uncompiled '
                     f'({uncompiled[name]:.1f} us); {us * rate / 1e4:.2f} % of one core at '
                     f'{rate:.0f} Hz'))
        goals.append((f'numerics: {name}', f'{us:.1f} us per step', '<= 10 us', us <= 10))
    summary['core_us_per_step'] = compiled
    summary['core_us_per_step_uncompiled'] = uncompiled


def inprocess_rtf(cfg: dict, path: str) -> float:
    """The in-process engine's real-time factor on one path: 'bag' (CDR, the recorder's bag
    written), 'cdr' (CDR, scored in memory from the bytes: the path before issue 23's
    lean one) or 'lean' (no CDR, scored in memory); scoring included."""
    from ..engine.inprocess import fly
    from .flightdata import FlightData
    from .score import score_bag, score_received
    cfg = copy.deepcopy(cfg)
    t0 = time.perf_counter()
    if path == 'bag':
        with tempfile.TemporaryDirectory(prefix='quad-bench-') as tmp:
            fly(cfg, Path(tmp) / 'flight')
            score_bag(Path(tmp) / 'flight')
            elapsed = time.perf_counter() - t0
    else:
        received = FlightData.receiving(cfg)
        if path == 'lean':
            fly(cfg, on_message=received.add_message, on_values=received.add_values)
        else:
            fly(cfg, on_message=received.add_message)
        score_received(received)
        elapsed = time.perf_counter() - t0
    return cfg['run']['duration_s'] / elapsed


def lean_sweep(workers: int, flights: int, duration_s: float) -> dict:
    """A `quad sweep --no-bag` of `flights` default flights (all four observers), seeds
    1.., on `workers` Dask workers: sim s per wall s and wall s per flight."""
    from .sweep import run_sweep
    jobs = [{'name': f'A-{seed}-mlnn', 'config': resolve(None, [], seed=seed,
                                                          duration_s=duration_s),
             'engine': 'inprocess', 'bag': False, 'shared_dir': None}
            for seed in range(1, flights + 1)]
    with tempfile.TemporaryDirectory(prefix='quad-bench-sweep-') as tmp:
        t0 = time.perf_counter()
        result = run_sweep(jobs, Path(tmp), None, workers, show_progress=False)
        wall = time.perf_counter() - t0
    if result['failures']:
        raise RuntimeError(f'bench sweep failed: {result["failures"]}')
    return {'sim_s_per_wall_s': flights * duration_s / wall, 'wall_s': wall,
            'flights': flights}


def study_group_seconds(duration_s: float) -> tuple[float, int] | None:
    """Wall seconds of one case and seed of the tuned study (`quad study --tuned
    docs/tuned/`: the open-loop flight with every observer at both settings, and each
    observer feeding at each setting), flown here one after another as the study's workers
    fly them (lean, scored in memory), and the number of its flights; None without the
    repository's docs/tuned files."""
    from .study import flight_config
    from .sweep import score_in_memory
    from .tuned_study import jobs, load_tuned
    folder = Path(__file__).resolve().parents[3] / 'docs' / 'tuned'
    if not list(folder.glob('*.yaml')):
        return None
    group = jobs(load_tuned([folder]), [101], duration_s, cases='A')
    t0 = time.perf_counter()
    for job in group:
        score_in_memory(flight_config(job))
    return time.perf_counter() - t0, len(group)


def inprocess_section(rows, goals, summary, seconds: float, quick: bool) -> None:
    smo_sets = ['run.observers=[smo]', 'controller.feedback=smo']
    inproc = {}
    for label, sets, what in (('smo', smo_sets, 'smo alone'),
                              ('four', [], 'mlnn, shlnn, ekf, smo')):
        cfg = resolve(None, sets, duration_s=seconds)
        for path in ('bag', 'cdr', 'lean'):
            inproc[f'{label}_{path}'] = inprocess_rtf(cfg, path)
        bag, cdr, lean = (inproc[f'{label}_{p}'] for p in ('bag', 'cdr', 'lean'))
        rows.append((f'in-process real-time factor, {what}, bag written and scored', bag,
                     f'{seconds:.0f} s flight'))
        rows.append((f'in-process real-time factor, {what}, CDR scored in memory', cdr,
                     f'{cdr / bag:.2f} x with the bag'))
        rows.append((f'in-process real-time factor, {what}, lean (no CDR), scored', lean,
                     f'{lean / cdr:.2f} x CDR in memory, {lean / bag:.2f} x with the bag'))
    for label, what, bag_goal, lean_goal in (('smo', 'smo alone', 100, 300),
                                             ('four', 'four observers', 40, 150)):
        bag, lean = inproc[f'{label}_bag'], inproc[f'{label}_lean']
        goals.append((f'in-process with bag, {what}', f'{bag:.1f} x real time',
                      f'>= {bag_goal} x', bag >= bag_goal))
        goals.append((f'in-process lean, {what}', f'{lean:.1f} x real time',
                      f'>= {lean_goal} x', lean >= lean_goal))
    summary['inprocess'] = inproc
    summary['inprocess_rtf'] = inproc['smo_cdr']
    flights, duration = (2, 5.0) if quick else (4, STUDY_DURATION_S)
    sweeps = {workers: lean_sweep(workers, flights, duration) for workers in (1, 2)}
    for workers, sweep in sweeps.items():
        rows.append((f'lean sweep, four observers, {workers} Dask worker(s) (sim s / wall s)',
                     sweep['sim_s_per_wall_s'],
                     f'{flights} flights of {duration:.0f} s in {sweep["wall_s"]:.1f} s'
                     + (f'; {sweep["sim_s_per_wall_s"] / sweeps[1]["sim_s_per_wall_s"]:.2f} x '
                        '1 worker' if workers == 2 else '')))
    summary['lean_sweep'] = {str(w): s for w, s in sweeps.items()}
    group_duration = 5.0 if quick else STUDY_DURATION_S
    measured = study_group_seconds(group_duration)
    if measured is None:
        rows.append(('tuned study projected (wall s)', None, 'not measured: no docs/tuned/'))
        return
    group_s, group_flights = measured
    scaling = sweeps[2]['sim_s_per_wall_s'] / sweeps[1]['sim_s_per_wall_s']
    projected = (group_s * STUDY_DURATION_S / group_duration
                 * STUDY_FLIGHTS / group_flights / scaling)
    rows.append((f'tuned study projected: {STUDY_FLIGHTS} lean flights of '
                 f'{STUDY_DURATION_S:.0f} s on 2 workers (wall s)', projected,
                 f'one case and seed ({group_flights} flights of {group_duration:.0f} s) in '
                 f'{group_s:.1f} s on one process, x {STUDY_FLIGHTS // group_flights}, over '
                 f'the 2-worker sweep\'s {scaling:.2f} x'))
    goals.append(('tuned study, 540 flights on 2 workers (projected)', f'{projected:.0f} s',
                  '<= 300 s', projected <= 300))
    summary['study_projected_s'] = projected
