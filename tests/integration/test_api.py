"""The Python API (docs/api.md): what it returns is what the command computes.

- `fly(...)` in process gives the fixed set's score.json files byte for byte, and
  `load(run).score()` gives its run folder's score.json (docs/testing.md "Numbers never
  change");
- `fly(...)` with a `quad fly --engine inprocess` command's options gives that command's
  run folder (score.json, config.json), with and without a bag;
- the arrays: error() is the MSE's error to the bit, named columns, to_pandas;
- errors: one exception type, the command's message, nothing half written.
The graph engine's side: tests/graph/test_api_graph.py.
"""
from __future__ import annotations

import inspect
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from quad_bringup import api as quad
from quad_bringup.config import ConfigError
from quad_bringup.evaluate.flightdata import ScoreError

FIXED_SET = Path(__file__).resolve().parents[1] / 'data' / 'fixed-set'
HANG_WATCHDOG_S = 600


def cli(*args, check=True) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, '-m', 'quad_bringup.cli', *map(str, args)],
                          capture_output=True, text=True, timeout=HANG_WATCHDOG_S)
    if check and proc.returncode not in (0, 3, 4):
        raise AssertionError(f'quad {args} exited {proc.returncode}: {proc.stderr[-3000:]}')
    return proc


def text_of(score: dict) -> str:
    """score.json's text of a score (write_score_files)."""
    return json.dumps(score, indent=1, sort_keys=True) + '\n'


@pytest.mark.parametrize('case,seed', [(c, s) for c in 'ABC' for s in (1, 2)])
def test_fly_and_load_give_the_fixed_set(tmp_path, case, seed):
    expected = (FIXED_SET / f'{case}-{seed}-mlnn.score.json').read_text()
    run = tmp_path / 'run'
    flight = quad.fly(case=case, seed=seed, duration=20, engine='inprocess', out=run,
                      quiet=True)
    assert (run / 'score.json').read_text() == expected
    assert text_of(flight.score()) == expected
    loaded = quad.load(run)
    assert text_of(loaded.score()) == expected
    assert text_of(quad.load(run / 'flight').score()) == expected      # the bag itself
    assert loaded.config == flight.config == json.loads((run / 'config.json').read_text())
    if (case, seed) == ('A', 1):
        in_memory = quad.fly(case=case, seed=seed, duration=20, engine='inprocess',
                             no_bag=True)
        assert in_memory.folder is None and in_memory.bag is None
        assert text_of(in_memory.score()) == expected
        for name in ('mlnn', 'shlnn', 'ekf', 'smo'):
            assert np.array_equal(in_memory.estimates[name].values,
                                  loaded.estimates[name].values), name


OPTIONS = dict(case='B', seed=3, duration=4, observers='mlnn,smo', feedback='smo',
               set={'plant.actuator.delay_s': 0.02, 'smo.k2': [2.0, 2.0, 2.0, 2.0, 2.0, 2.0]},
               no_wind=True)
CLI_OPTIONS = ['--case', 'B', '--seed', '3', '--duration', '4', '--observers', 'mlnn,smo',
               '--feedback', 'smo', '--set', 'plant.actuator.delay_s=0.02',
               '--set', 'smo.k2=[2, 2, 2, 2, 2, 2]', '--no-wind']


@pytest.mark.parametrize('no_bag', [False, True])
def test_fly_is_quad_fly_in_process(tmp_path, no_bag):
    bag = ['--no-bag'] if no_bag else []
    cli('fly', '--engine', 'inprocess', *bag, '--quiet', *CLI_OPTIONS, '--out',
        tmp_path / 'cli')
    flight = quad.fly(**OPTIONS, engine='inprocess', no_bag=no_bag, out=tmp_path / 'api',
                      quiet=True)
    def files(folder):
        return sorted(p.relative_to(folder).as_posix() for p in folder.rglob('*')
                      if p.is_file() and 'plots' not in p.parts)
    names = files(tmp_path / 'cli')
    assert names == files(tmp_path / 'api')
    assert ('flight/metadata.yaml' in names) is not no_bag
    assert (tmp_path / 'cli' / 'plots' / 'states.png').is_file()      # the command plots
    assert flight.plot(tmp_path / 'api' / 'plots')[0].name == 'states.png'
    for name in ('score.json', 'table.md', 'config.json', 'config.yaml'):
        assert (tmp_path / 'cli' / name).read_bytes() == (tmp_path / 'api' / name).read_bytes()
    assert text_of(flight.score()) == (tmp_path / 'cli' / 'score.json').read_text()
    assert flight.config['smo']['k2'] == [2.0] * 6
    assert flight.config['plant']['wind']['enabled'] is False


def test_the_arrays_are_the_scored_ones(tmp_path):
    flight = quad.fly(case='A', seed=4, duration=3, observers=['mlnn', 'smo', 'truth'],
                      feedback='smo', engine='inprocess', out=tmp_path / 'run', quiet=True)
    score = flight.score()
    steps = 600
    assert flight.t.shape == flight.stamps.shape == (steps,)
    assert flight.t[1] == pytest.approx(0.005) and flight.stamps.dtype == np.int64
    assert flight.truth.values.shape == (steps, 12)
    assert flight.truth.columns == quad.STATE_COLUMNS
    assert flight.measurement.columns == ('x', 'y', 'z', 'phi', 'theta', 'psi')
    assert flight.control.columns == ('U1', 'U2', 'U3', 'U4')
    assert flight.observers == ('mlnn', 'smo', 'truth')
    assert flight.topics['/observers/smo/estimate'] is flight.estimates['smo']
    assert flight.topics['/quad/control'] is flight.control and len(flight.topics) == 7
    assert np.array_equal(flight.truth['z'], flight.truth.values[:, 4])
    assert np.array_equal(np.asarray(flight.truth), flight.truth.values)
    assert flight.truth[['x', 'theta']].shape == (steps, 2)
    assert np.all(flight.control['U1'] > 0)
    for name in ('mlnn', 'smo', 'measurement'):
        error = flight.error(name)
        assert error.columns == (quad.MEASUREMENT_COLUMNS if name == 'measurement'
                                 else quad.STATE_COLUMNS)
        for state in quad.MEASUREMENT_COLUMNS:       # bit for bit, as the scorer takes it
            assert float(np.mean(error[state] ** 2)) == score['mse'][name][state], (name, state)
        for state in ('x_dot', 'psi_dot'):
            if name != 'measurement':
                assert float(np.mean(error[state] ** 2)) == score['mse_rates'][name][state]
    windowed = flight.score(window=(1.0, 2.0))
    assert float(np.mean(flight.error('smo', window=(1.0, 2.0))['y'] ** 2)) == \
        windowed['mse']['smo']['y']
    scored = quad.score(tmp_path / 'run', window='1:2')[0]
    assert scored.pop('bag') == str(tmp_path / 'run') and scored == windowed
    assert flight.events == sorted(flight.events, key=lambda e: e['t'])
    with pytest.raises(quad.QuadError, match="no column 'q'.*columns: x, x_dot"):
        flight.truth['q']
    with pytest.raises(quad.QuadError, match="no series 'ekf'"):
        flight.error('ekf')
    with pytest.raises(ValueError):
        flight.truth.values[0, 0] = 1.0             # read-only views of the flight
    # the configuration it flew, flown again, is the same flight
    again = quad.fly(config=flight.config, engine='inprocess', no_bag=True)
    assert again.score() == score


def test_to_pandas(tmp_path):
    import pandas as pd                     # pinned in ros2_ws/requirements.txt: it must run
    flight = quad.fly(case='A', seed=5, duration=2, observers='smo', feedback='smo',
                      engine='inprocess', no_bag=True)
    frame = flight.to_pandas()
    assert isinstance(frame, pd.DataFrame) and frame.index.name == 't'
    assert len(frame) == 400
    assert np.array_equal(frame[('smo', 'theta')].to_numpy(), flight.estimates['smo']['theta'])
    assert np.array_equal(frame[('control', 'U1')].to_numpy(), flight.control['U1'])
    assert set(frame.columns.get_level_values('series')) == {
        'truth', 'measurement', 'reference', 'control', 'smo'}
    one = flight.truth.to_pandas()
    assert list(one.columns) == list(quad.STATE_COLUMNS) and np.array_equal(one.index, flight.t)
    scores = quad.score([flight])
    table = scores.to_pandas()
    assert len(table) == 2 * 6 and set(table['observer']) == {'smo', 'measurement'}
    row = table[(table.observer == 'smo') & (table.state == 'phi')]
    assert row['mse'].item() == flight.score()['mse']['smo']['phi']


def test_to_pandas_without_pandas_says_how_to_get_it(monkeypatch):
    flight = quad.fly(case='A', seed=5, duration=0.5, observers='smo', feedback='smo',
                      engine='inprocess', no_bag=True)
    monkeypatch.setitem(sys.modules, 'pandas', None)           # as if not installed
    with pytest.raises(quad.QuadError, match='needs pandas.*pip install pandas'):
        flight.to_pandas()
    with pytest.raises(quad.QuadError, match='needs pandas'):
        quad.score([flight]).to_pandas()


def test_compare_is_quad_score_compare(tmp_path):
    runs = []
    for seed in (1, 2, 3):
        runs.append(tmp_path / f'run-{seed}')
        quad.fly(case='A', seed=seed, duration=3, observers='mlnn,smo', feedback='mlnn',
                 engine='inprocess', out=runs[-1], quiet=True)
    printed = cli('score', *runs, '--compare', 'mlnn,smo', '--format', 'json').stdout
    result = quad.compare(runs, 'mlnn,smo')
    assert json.dumps(result, indent=1, sort_keys=True) + '\n' == printed
    assert cli('score', *runs, '--compare', 'mlnn,smo').stdout == result.table()
    flights = [quad.load(run) for run in runs]
    assert quad.compare(flights, ('mlnn', 'smo'))['comparisons'] == result['comparisons']
    assert quad.compare([f.score() for f in flights], ['mlnn,smo'])['comparisons'] == \
        result['comparisons']
    many = quad.score(runs)
    assert [s['bag'] for s in many] == list(map(str, runs)) and many.problems == []
    assert many.summary() == json.loads(cli('score', *runs, '--format', 'json').stdout)
    # the command's messages
    proc = cli('score', *runs, '--compare', 'mlnn,ekf', check=False)
    with pytest.raises(ConfigError) as refused:
        quad.compare(runs, 'mlnn,ekf')
    assert proc.returncode == 2 and str(refused.value) in proc.stderr
    assert "no scored bag has observer 'ekf'" in str(refused.value)
    with pytest.raises(quad.QuadError, match='an observer compared with itself'):
        quad.compare(runs, 'smo,smo')
    with pytest.raises(quad.QuadError, match='at most 1 paired flight'):
        quad.compare(runs[:1], 'mlnn,smo')


def test_sweep_is_quad_sweep(tmp_path):
    common = dict(cases='A,B', seeds='1-2', observers='mlnn,smo', duration=2,
                  engine='inprocess', no_bag=True, workers=2, quiet=True)
    sweep = quad.sweep(**common, feedback=['smo'], out=tmp_path / 'api')
    cli('sweep', '--cases', 'A,B', '--seeds', '1-2', '--observers', 'mlnn,smo', '--duration',
        '2', '--engine', 'inprocess', '--no-bag', '--workers', '2', '--quiet',
        '--feedback', 'smo', '--out', tmp_path / 'cli')
    names = ['A-1-smo', 'A-2-smo', 'B-1-smo', 'B-2-smo']
    assert [s['bag'] for s in sweep] == names and sweep.failures == []
    for name, score in zip(names, sweep):
        text = (tmp_path / 'cli' / name / 'score.json').read_text()
        assert (tmp_path / 'api' / name / 'score.json').read_text() == text
        assert text_of({k: v for k, v in score.items() if k != 'bag'}) == text
    written = json.loads((tmp_path / 'cli' / 'summary.json').read_text())
    summary = sweep.summary()
    for key in ('throughput',):
        written.pop(key), summary.pop(key)
    assert summary == written
    assert sweep.wall_s > 0 and sweep.sim_s == pytest.approx(8.0)
    comparison = quad.compare(sweep, 'mlnn,smo')
    assert [row['n'] for row in comparison['comparisons']] == [2] * 12


def test_a_bad_option_is_one_error_with_the_commands_message(tmp_path):
    out = tmp_path / 'run'
    with pytest.raises(quad.QuadError, match="unknown option 'cse' \\(did you mean 'case'"):
        quad.fly(cse='A', engine='inprocess', out=out)
    with pytest.raises(quad.ConfigError, match="unknown observer 'foo'") as refused:
        quad.fly(observers='mlnn,foo', engine='inprocess', out=out)
    proc = cli('fly', '--engine', 'inprocess', '--observers', 'mlnn,foo', '--out', out,
               check=False)
    assert proc.returncode == 2
    assert f'quad: configuration error: {refused.value}' in proc.stderr
    with pytest.raises(quad.QuadError, match="run.case 'D' is not one of"):
        quad.fly(case='D', engine='inprocess', out=out)
    with pytest.raises(quad.QuadError, match='unknown configuration key'):
        quad.fly(set={'plant.nonsense': 1}, engine='inprocess', out=out)
    with pytest.raises(quad.QuadError, match='--engine must be graph or inprocess'):
        quad.fly(engine='gazebo', out=out)
    with pytest.raises(quad.QuadError, match='--no-bag needs --engine inprocess'):
        quad.fly(no_bag=True, out=out)
    with pytest.raises(quad.QuadError, match='lockstep only'):
        quad.fly(realtime=True, engine='inprocess', out=out)
    with pytest.raises(quad.QuadError, match='injects no faults'):
        quad.fly(set={'run.faults': [{'node': 'smo', 'at_s': 1.0, 'kind': 'silent'}]},
                 engine='inprocess', out=out)
    with pytest.raises(quad.QuadError, match='--foxglove needs the graph'):
        quad.fly(foxglove=8765, engine='inprocess', out=out)
    with pytest.raises(quad.QuadError, match='unknown option'):
        quad.sweep(case='A', engine='inprocess', no_bag=True, out=out)
    with pytest.raises(quad.QuadError, match='--seeds'):
        quad.sweep(seeds='3-1', engine='inprocess', no_bag=True, out=out)
    with pytest.raises(quad.QuadError, match='--window'):
        quad.score([], window='2:1')
    assert not out.exists()                          # nothing was written
    (out / 'x').mkdir(parents=True)
    with pytest.raises(quad.RunFolderExists, match='exists already'):
        quad.fly(engine='inprocess', duration=1, out=out)
    assert isinstance(quad.RunFolderExists('x'), FileExistsError)


def test_a_failed_in_process_flight_leaves_no_run_folder(tmp_path, monkeypatch):
    import quad_bringup.engine.inprocess as engine

    def fails(cfg, bag_dir=None, **kw):
        Path(bag_dir).mkdir(parents=True)
        (Path(bag_dir) / 'flight_0.mcap').write_bytes(b'half')
        raise RuntimeError('the engine failed')

    monkeypatch.setattr(engine, 'fly', fails)
    with pytest.raises(RuntimeError, match='the engine failed'):
        quad.fly(engine='inprocess', duration=1, out=tmp_path / 'run')
    assert not (tmp_path / 'run').exists()


def test_load_refuses_what_is_no_flight_with_a_reason(tmp_path):
    with pytest.raises(ScoreError, match='no such run folder or bag'):
        quad.load(tmp_path / 'missing')
    (tmp_path / 'junk.mcap').write_bytes(b'not a bag at all')
    with pytest.raises(quad.QuadError):
        quad.load(tmp_path / 'junk.mcap')
    quad.fly(case='A', seed=1, duration=1, observers='smo', feedback='smo',
             engine='inprocess', no_bag=True, out=tmp_path / 'nobag')
    with pytest.raises(ScoreError, match='without a bag'):
        quad.load(tmp_path / 'nobag')
    # a truncated bag is no error: what it holds, and its problems
    quad.fly(case='A', seed=1, duration=3, observers='smo', feedback='smo',
             engine='inprocess', out=tmp_path / 'run')
    mcap = next((tmp_path / 'run' / 'flight').glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) * 2 // 3])
    cut = quad.load(tmp_path / 'run')
    assert 0 < len(cut.t) < 600 and cut.problems
    assert set(cut.problems) <= set(cut.score()['problems'])
    assert 0 < len(cut.wind) <= len(cut.t)          # the bag's plant series too, as far
    scores = quad.score([tmp_path / 'run', tmp_path / 'junk.mcap'])
    assert len(scores) == 1 and [p['scored'] for p in scores.problems][-1] is False


def test_the_public_names_are_listed_and_documented():
    assert sorted(set(quad.__all__)) == sorted(quad.__all__)
    for name in quad.__all__:
        obj = getattr(quad, name)
        if callable(obj):
            assert inspect.getdoc(obj), name
    for function, options in ((quad.fly, quad.FLY_OPTIONS), (quad.sweep, quad.SWEEP_OPTIONS),
                              (quad.configure, quad.CONFIG_OPTIONS)):
        assert list(inspect.signature(function).parameters) == list(options)
    for name in ('fly', 'load', 'score', 'sweep', 'compare', 'Flight', 'TimeSeries'):
        assert f'`{name}' in (Path(__file__).resolve().parents[2] / 'docs' / 'api.md').read_text()
    doc = inspect.getdoc(quad.Flight)
    assert '(N, 12)' in doc and 'ns' in doc
    assert '(n,)' in inspect.getdoc(quad.TimeSeries)


def test_the_command_lines_options_are_the_apis_keywords():
    from quad_bringup.cli import build_parser
    from quad_bringup.cli.common import config_from_args, options_from_args
    parse = build_parser().parse_args
    args = parse(['fly', '--seed', '0', '--case', 'C', '--duration', '2', '--observers',
                  'smo,truth', '--feedback', 'smo', '--no-noise', '--set', 'smo.k1=[1,1,1,1,1,1]'])
    assert options_from_args(args) == {
        'case': 'C', 'seed': 0, 'duration': 2.0, 'observers': 'smo,truth', 'feedback': 'smo',
        'set': ['smo.k1=[1,1,1,1,1,1]'], 'no_noise': True}
    cfg = config_from_args(args)
    assert cfg == quad.configure(case='C', seed=0, duration=2, observers=['smo', 'truth'],
                                 feedback='smo', no_noise=True, set={'smo.k1': [1] * 6})
    assert cfg['run']['seed'] == 0 and cfg['run']['truth_oracle'] is True
    assert quad.configure(config=cfg) == cfg                 # a resolved one is its own overlay
    assert options_from_args(parse(['fly'])) == {}


def test_the_plants_recorded_series_come_from_the_bag(tmp_path):
    """wind, rotor speeds and commands: what the engine recorded, bit for bit, on the
    flight's steps; a flight without a bag says it has none."""
    import copy

    from quad_bringup.engine.inprocess import fly as engine_fly
    cfg = quad.configure(case='B', seed=6, duration=2, observers='smo', feedback='smo')
    record = engine_fly(copy.deepcopy(cfg), tmp_path / 'flight')
    flight = quad.load(tmp_path / 'flight')
    assert flight.wind.columns == ('wx', 'wy', 'wz') and flight.wind.values.shape == (400, 3)
    assert np.array_equal(flight.wind.values, record.wind)
    assert np.array_equal(flight.rotor_speeds.values, record.rotor_speeds)
    assert np.array_equal(flight.rotor_cmd.values, record.rotor_cmd)
    assert np.array_equal(flight.wind.stamps, flight.stamps)
    assert np.all(flight.plant_series('rotor_thrusts').values > 0)
    assert np.any(flight.wind.values != 0)
    calm = quad.fly(case='B', seed=6, duration=1, observers='smo', feedback='smo',
                    no_wind=True, engine='inprocess', out=tmp_path / 'calm', quiet=True)
    assert np.all(calm.wind.values == 0) and len(calm.wind) == 200
    in_memory = quad.fly(case='B', seed=6, duration=1, observers='smo', feedback='smo',
                         engine='inprocess', no_bag=True)
    with pytest.raises(quad.QuadError, match='no bag'):
        in_memory.wind
    with pytest.raises(quad.QuadError, match="no plant series 'gust'"):
        flight.plant_series('gust')
