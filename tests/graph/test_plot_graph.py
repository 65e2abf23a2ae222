"""quad_bringup.evaluate.plot: the paper's Figures 4-7 (and the estimation errors) from one real
bag. Figures without a flight (synthetic data, errors): tests/quad_bringup/test_plot.py.

One short real flight on the node graph (smo + ekf, SMO feedback) per module. The figures'
contents are read back from the matplotlib objects (figure_spec), and the plotted error is
checked against the bag decoded independently by the rosbags reader (its own CDR decoder;
Euler angles from the quaternion computed here, not by quad_msgs_py).
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from evalutil import png_size
from graphutil import flies_the_graph, fly, read_bag_rosbags

from quad_bringup.evaluate import plot as P
from quad_bringup.record.bag import BagWriter, open_bag, qos_yaml
from quad_bringup.evaluate.flightdata import FlightData
from quad_msgs_py import topics as T

pytestmark = pytest.mark.graph

OBSERVERS = ('smo', 'ekf')
STATES = ('x', 'y', 'z', 'phi', 'theta', 'psi')
UNITS = {'x': 'm', 'y': 'm', 'z': 'm', 'phi': 'rad', 'theta': 'rad', 'psi': 'rad'}
DURATION_S = 5
RATE_HZ = 200


@pytest.fixture(scope='module')
@flies_the_graph
def flight(tmp_path_factory):
    run = fly(tmp_path_factory.mktemp('plot') / 'run', '--duration', str(DURATION_S),
              '--observers', ','.join(OBSERVERS), '--feedback', 'smo', '--seed', '3')
    assert run['score']['outcome'] == 'completed', run['score']
    return run


@pytest.fixture(scope='module')
def bag(flight):
    return flight['out'] / 'flight'


@pytest.fixture(scope='module')
def figures(bag):
    return P.build_figures(FlightData(bag))


@pytest.fixture(scope='module')
def specs(figures):
    return {name: P.figure_spec(fig) for name, fig in figures.items()}


def test_plot_bag_writes_valid_small_pngs(bag, tmp_path):
    paths = P.plot_bag(bag, tmp_path / 'plots')
    assert [p.name for p in paths] == ['states.png', 'controls.png', 'errors.png',
                                       'measurement.png']
    for p in paths:
        assert p.parent == tmp_path / 'plots'
        assert 10_000 < p.stat().st_size < 400_000, (p, p.stat().st_size)
        w, h = png_size(p)
        assert 400 <= w <= 1000 and 300 <= h <= 800, (p, w, h)
    # default folder: RUN/plots next to RUN/flight (docs/protocol.md "Run folder": DIR/plots/*.png)
    assert P.default_out_dir(bag) == bag.parent / 'plots'
    assert P.default_out_dir(next(bag.glob('*.mcap'))) == bag.parent / 'plots'


def test_titles_name_case_seed_feedback_and_sampling(specs, flight):
    assert (flight['score']['case'], flight['score']['seed']) == ('A', 3)
    for name, spec in specs.items():
        assert spec['title'].startswith('Case A, seed 3: '), (name, spec['title'])
        assert 'feedback smo' in spec['title'] and 'completed' in spec['title']
        assert 'every sample' in spec['title']          # 1000 steps: nothing thinned


def test_state_figure_axes_units_and_legend(specs):
    spec = specs['states']
    assert [a['ylabel'] for a in spec['axes']] == [f'{s} ({UNITS[s]})' for s in STATES]
    assert all(a['xlabel'] == 'time (s)' for a in spec['axes'])
    assert spec['legend'] == ['truth', 'reference', *OBSERVERS]
    n = DURATION_S * RATE_HZ
    for ax in spec['axes']:
        assert set(ax['lines']) == {'truth', 'reference', *OBSERVERS}
        for t, y in ax['lines'].values():
            assert len(t) == len(y) == n and np.all(np.isfinite(y))
            assert t[0] == 0.0 and t[-1] == pytest.approx((n - 1) / RATE_HZ)


def test_control_figure_axes_units(specs):
    spec = specs['controls']
    assert [a['ylabel'] for a in spec['axes']] == ['U1 (N)', 'U2 (N m)', 'U3 (N m)', 'U4 (N m)']
    assert all(a['xlabel'] == 'time (s)' for a in spec['axes'])
    u1 = spec['axes'][0]['lines']['commanded'][1]
    assert 0.0 < np.median(u1) < 20.0           # thrust of a 0.65 kg vehicle, N


def test_error_and_measurement_figures_axes_and_legend(specs, flight):
    spec = specs['errors']
    assert [a['ylabel'] for a in spec['axes']] == [f'{s} error ({UNITS[s]})' for s in STATES]
    assert all(a['xlabel'] == 'time (s)' for a in spec['axes'])
    assert spec['legend'] == list(OBSERVERS)
    for ax, s in zip(spec['axes'], STATES):     # titles carry score.json's MSE (Table 4)
        for name in OBSERVERS:
            m = re.search(rf'\b{name} ([0-9.e+-]+)', ax['title'])
            assert m, ax['title']
            assert float(m.group(1)) == pytest.approx(flight['score']['mse'][name][s], rel=6e-3)
    meas = specs['measurement']
    assert meas['legend'] == ['truth', 'measurement']
    assert [a['ylabel'] for a in meas['axes']] == [f'{s} ({UNITS[s]})' for s in STATES]


def _euler_zyx(q):
    x, y, z, w = q.x, q.y, q.z, q.w
    phi = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    psi = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return phi, theta, psi


def _measured(msg):
    p = msg.pose.pose.position
    return np.array([p.x, p.y, p.z, *_euler_zyx(msg.pose.pose.orientation)])


def _stamp(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_error_data_is_truth_minus_estimate_from_the_independent_reader(specs, bag):
    msgs, _ = read_bag_rosbags(bag)
    truth = {_stamp(m): _measured(m) for _, m in msgs[T.TRUTH]}
    errors = specs['errors']['axes']
    checked = 0
    for name in OBSERVERS:
        est = {_stamp(m): _measured(m) for _, m in msgs[T.estimate_topic(name)]}
        for k in (0, 1, 537, DURATION_S * RATE_HZ - 1):
            s = round(k * 1e9 / RATE_HZ)
            expected = truth[s] - est[s]
            expected[3:] = np.arctan2(np.sin(expected[3:]), np.cos(expected[3:]))
            for j, ax in enumerate(errors):
                t, e = ax['lines'][name]
                i = int(np.flatnonzero(np.isclose(t, s / 1e9, rtol=0, atol=1e-9))[0])
                assert e[i] == pytest.approx(expected[j], abs=1e-9), (name, k, STATES[j])
                checked += 1
        # and the estimate drawn in the state figure is the recorded one
        t, y = specs['states']['axes'][0]['lines'][name]
        assert y[537] == pytest.approx(est[round(537 * 1e9 / RATE_HZ)][0], abs=1e-12)
    assert checked == len(OBSERVERS) * 4 * 6
    # the errors are not trivially zero: the check above can fail
    assert max(np.max(np.abs(ax['lines']['smo'][1])) for ax in errors) > 1e-3


def test_long_series_keep_each_buckets_min_and_max_and_say_so(bag):
    figs = P.build_figures(FlightData(bag), max_points=100)
    spec = P.figure_spec(figs['states'])
    assert P.bucket_size(1000, 100) == 20
    assert P.bucket_size(1000, 1000) == 1
    assert 'min and max of every 20 samples (100 ms buckets at 200 Hz)' in spec['title']
    full = P.figure_spec(P.build_figures(FlightData(bag))['states'])
    assert 'every sample' in full['title']
    for axis, axis_full in zip(spec['axes'], full['axes']):
        for name, (t, y) in axis['lines'].items():
            t_full, y_full = axis_full['lines'][name]
            assert len(t) <= 100
            # every plotted point is a sample of the full series ...
            steps = np.round(np.asarray(t) * RATE_HZ).astype(int)
            index = {s: i for i, s in enumerate(np.round(np.asarray(t_full) * RATE_HZ).astype(int))}
            np.testing.assert_array_equal(np.asarray(y), np.asarray(y_full)[[index[s] for s in steps]])
            # ... and each bucket's extremes are among them
            buckets = np.round(np.asarray(t_full) * RATE_HZ).astype(int) // 20
            for b in np.unique(buckets):
                values = np.asarray(y_full)[buckets == b]
                kept = np.asarray(y)[steps // 20 == b]
                assert np.nanmax(values) in kept and np.nanmin(values) in kept


def _filtered_bag(src, dst, drop):
    """A copy of src without the topics for which drop(topic) is true (same quad_run)."""
    reader = open_bag(src)
    meta = reader.metadata('quad_run')
    with BagWriter(dst) as w:
        added = set()
        for topic, type_name, log_time, data in reader.messages():
            if drop(topic):
                continue
            if topic not in added:
                w.add_topic(topic, type_name, qos_yaml())
                added.add(topic)
            w.write(topic, data, log_time)
        w.add_metadata('quad_run', meta)
    return dst


def test_bag_without_estimates_or_reference_still_plots_what_exists(bag, tmp_path):
    thin = _filtered_bag(bag, tmp_path / 'thin',
                         lambda t: t == T.REFERENCE or T.observer_from_topic(t) is not None)
    paths = P.plot_bag(thin, tmp_path / 'out')
    assert len(paths) == 4 and all(png_size(p) for p in paths)
    specs = P.figure_specs(thin)
    assert specs['states']['legend'] == ['truth']
    assert specs['errors']['legend'] == []
    assert all(ax['lines'] == {} for ax in specs['errors']['axes'])
    assert specs['controls']['legend'] == ['commanded']
    assert specs['states']['title'].startswith('Case A, seed 3: ')


def test_truth_oracle_is_not_plotted_as_an_observer(bag, tmp_path):
    # a copy of the bag where the smo estimates appear under the oracle's name
    reader = open_bag(bag)
    dst = tmp_path / 'oracle'
    with BagWriter(dst) as w:
        added = set()
        for topic, type_name, log_time, data in reader.messages():
            if topic == T.estimate_topic('smo'):
                topic = T.estimate_topic(T.ORACLE_NAME)
            if topic not in added:
                w.add_topic(topic, type_name, qos_yaml())
                added.add(topic)
            w.write(topic, data, log_time)
        w.add_metadata('quad_run', reader.metadata('quad_run'))
    assert T.ORACLE_NAME in FlightData(dst).estimates
    specs = P.figure_specs(dst)
    assert specs['states']['legend'] == ['truth', 'reference', 'ekf']
    assert specs['errors']['legend'] == ['ekf']
