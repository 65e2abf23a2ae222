"""`quad plot BAG`: the paper's Figures 4-7 for one recorded flight, as PNG.

Everything comes from the bag, decoded by the scorer's loader (`flightdata.FlightData`), so the
figures show exactly what `quad score` scores:

- ``states.png`` (Fig. 4-6 for the bag's case): the six measured states x, y, z, phi,
  theta, psi over time: truth (the plant's true state), the controller's reference (incl.
  the desired roll and pitch of the x-y loop) and each observer's estimate;
- ``controls.png`` (Fig. 7): the commanded U1 (N), U2, U3, U4 (N m) of /quad/control;
- ``errors.png``: estimation error truth - estimate per state and observer (angles
  wrapped to [-pi, pi]), each panel titled with the observers' MSE over the whole flight
  (the score's Table 4 numbers, computed from every sample, not only the plotted ones);
- ``measurement.png``: the noisy measurement against the truth.

The diagnostic `truth` oracle is not an estimator and is left out. Long series are
decimated for speed, peaks kept: a flight of more than `max_points` steps has its step grid
cut into buckets of k consecutive steps (k = ceil(steps / (max_points // 2)), so at most
max_points // 2 buckets), and each line keeps, per bucket, its smallest and its largest
sample (both, in time order; one if they coincide): at most `max_points` points per line,
and every extreme of the full series is drawn (a bucket is a fraction of a pixel column
at the default 2500: 16 steps = 80 ms of a 100 s flight, where a panel is ~330 px wide).
Flights of up to `max_points` steps are plotted sample by sample. The figure's title
states the rule and k. Figures are built on `matplotlib.figure.Figure` with the Agg
canvas (no pyplot, no display, no global backend change). `figure_spec` reads back what a
figure shows (titles, axis labels, legend entries, the plotted data), for tests and tools.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quad_msgs_py import topics as T
from quad_plant.angles import wrap_angle_error
from quad_plant.dynamics import MEASURED_INDICES, MEASURED_NAMES

from .flightdata import FlightData, ScoreError, Series
from .score import ANGLE_NAMES, CONTROL_NAMES, mse_row, score_flight

__all__ = ['FIGURE_NAMES', 'DEFAULT_MAX_POINTS', 'ScoreError', 'plot_bag', 'plot_flight',
           'build_figures', 'figure_spec', 'figure_specs', 'default_out_dir', 'stride',
           'bucket_size', 'decimate']

FIGURE_NAMES = ('states', 'controls', 'errors', 'measurement')
DEFAULT_MAX_POINTS = 2500
DPI = 80
FIGSIZE_GRID = (9.0, 7.0)        # 720 x 560 px at DPI 80
TIME_LABEL = 'time (s)'
CONTROL_UNITS = {'U1': 'N', 'U2': 'N m', 'U3': 'N m', 'U4': 'N m'}
TRUTH_LABEL = 'truth'
REFERENCE_LABEL = 'reference'
MEASUREMENT_LABEL = 'measurement'
# Fixed colours per built-in observer, so a name looks the same in every figure and bag.
OBSERVER_COLORS = {'mlnn': 'tab:blue', 'shlnn': 'tab:orange', 'smo': 'tab:green',
                   'ekf': 'tab:purple'}
_SPARE_COLORS = ('tab:brown', 'tab:pink', 'tab:olive', 'tab:cyan', 'tab:gray', 'gold')
_LEGEND_FIRST = {TRUTH_LABEL: 0, REFERENCE_LABEL: 1, MEASUREMENT_LABEL: 2}
_PNG_METADATA = {'Software': None}   # no version string: same data, same bytes


def unit(state: str) -> str:
    return 'rad' if state in ANGLE_NAMES else 'm'


def stride(n_steps: int, max_points: int = DEFAULT_MAX_POINTS) -> int:
    """k such that every k-th of n_steps steps gives at most max_points points (k >= 1)."""
    if max_points < 1:
        raise ValueError(f'max_points must be at least 1, got {max_points}')
    return max(1, math.ceil(n_steps / max_points))


def bucket_size(n_steps: int, max_points: int = DEFAULT_MAX_POINTS) -> int:
    """k, the steps per min/max bucket: 1 (no decimation) for n_steps <= max_points, else
    ceil(n_steps / (max_points // 2)) (at most max_points // 2 buckets, 2 points each)."""
    if max_points < 1:
        raise ValueError(f'max_points must be at least 1, got {max_points}')
    if n_steps <= max_points:
        return 1
    return stride(n_steps, max(1, max_points // 2))


def decimate(positions: np.ndarray, y: np.ndarray, every: int) -> np.ndarray:
    """Indices (sorted) of the samples a decimated line keeps: per bucket of `every`
    consecutive grid positions (positions: each sample's index on the step grid, sorted),
    the sample of the smallest and of the largest y (ties: the first smallest, the last
    largest); all indices for every = 1. NaN counts as the largest."""
    n = len(y)
    if every <= 1 or n <= 2:
        return np.arange(n)
    bucket = positions // every
    order = np.lexsort((y, bucket))           # by bucket, then by value (stable)
    sb = bucket[order]
    starts = np.flatnonzero(np.r_[True, sb[1:] != sb[:-1]])
    ends = np.r_[starts[1:], n] - 1
    return np.union1d(order[starts], order[ends])


def default_out_dir(bag_path) -> Path:
    """Where a run keeps its plots: RUN/plots for the bag RUN/flight (or RUN/flight/x.mcap)."""
    p = Path(bag_path)
    if p.is_file() and (p.parent / 'metadata.yaml').is_file():
        p = p.parent
    return p.parent / 'plots'


def _observers(data: FlightData) -> list[str]:
    """The bag's estimators, in the configured order (then any others, sorted)."""
    present = [n for n in data.estimates if n != T.ORACLE_NAME and data.estimates[n]]
    cfg_order = (((data.run or {}).get('config') or {}).get('run') or {}).get('observers') or []
    ordered = [n for n in cfg_order if n in present]
    return ordered + sorted(n for n in present if n not in ordered)


def _colors(names) -> dict[str, str]:
    spare = iter(_SPARE_COLORS)
    return {n: OBSERVER_COLORS.get(n) or next(spare, 'black') for n in names}


def _feedback_text(data: FlightData) -> str:
    names = []
    for _, name in sorted(data.feedback, key=lambda x: x[0]):
        if not names or names[-1] != name:
            names.append(name)
    if not names:
        cfg = ((data.run or {}).get('config') or {}).get('controller') or {}
        names = [cfg['feedback']] if cfg.get('feedback') else []
    return ' -> '.join(names) if names else 'unknown'


class _Grid:
    """The flight's step grid (every stamp any series has) and its min/max buckets."""

    def __init__(self, data: FlightData, max_points: int):
        series = [Series.of(x) for x in (data.truth, data.measurement, data.reference,
                                         data.control, *data.estimates.values())]
        stamps = [x.stamps for x in series if len(x)]
        self.all = np.unique(np.concatenate(stamps)) if stamps else np.zeros(0, np.int64)
        self.every = bucket_size(len(self.all), max_points)

    def lines(self, stamps: np.ndarray, values: np.ndarray) -> list:
        """[(t in s, y)] per column of values (rows at stamps, on the grid), decimated."""
        if not len(stamps):
            return [(np.zeros(0), np.zeros(0)) for _ in range(values.shape[1])]
        t = stamps / 1e9
        positions = np.searchsorted(self.all, stamps)
        out = []
        for j in range(values.shape[1]):
            y = values[:, j]
            keep = decimate(positions, y, self.every)
            out.append((t[keep], y[keep]))
        return out

    def select(self, series, columns) -> list:
        """[(t, y)] per column of a series (a Series or a {stamp: vector} mapping)."""
        series = Series.of(series)
        if not len(series):
            return [(np.zeros(0), np.zeros(0)) for _ in columns]
        return self.lines(series.stamps, series.array[:, list(columns)])


#: Fixed margins (inches) instead of constrained layout, which took a third of the
#: plotting time (it measures every tick label of every axes before each draw): room for
#: the two-line title above, the legend below, the tick and axis labels at the sides.
_MARGINS_IN = {'left': 0.68, 'right': 0.14, 'top': 0.66, 'bottom': 0.78}


def _new_figure(nrows, ncols, figsize):
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, dpi=DPI)
    w, h = figsize
    m = _MARGINS_IN
    fig.subplots_adjust(left=m['left'] / w, right=1.0 - m['right'] / w,
                        top=1.0 - m['top'] / h, bottom=m['bottom'] / h,
                        wspace=0.22, hspace=0.42)
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False).ravel()
    return fig, list(axes)


def _title_maker(data: FlightData, every: int, rate_hz):
    """title(what): 'Case A, seed 1: <what>' and a line with feedback, outcome, decimation."""
    run = data.run or {}
    try:
        outcome = score_flight(data)['outcome']
    except Exception:          # a title must never stop the plot
        outcome = 'unknown'
    thin = 'every sample' if every == 1 else (
        f'min and max of every {every} samples'
        + (f' ({every / rate_hz * 1e3:g} ms buckets at {rate_hz:g} Hz)' if rate_hz else ''))
    second = f"feedback {_feedback_text(data)}, {outcome}; plotted: {thin}"
    first = f"Case {run.get('case', '?')}, seed {run.get('seed', '?')}: "
    return lambda what: f'{first}{what}\n{second}'


def unique_legend(axes) -> tuple[list, list]:
    """The handles and labels of every axis, each label once (one legend for a figure)."""
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    return handles, labels


def _finish(fig, axes, title, empty_note=None):
    handles, labels = unique_legend(axes)
    for ax in axes:
        if empty_note and not any(not ln.get_label().startswith('_') for ln in ax.lines):
            ax.text(0.5, 0.5, empty_note, transform=ax.transAxes, ha='center', va='center',
                    fontsize=8, color='0.4')
    fig.suptitle(title, fontsize=9, y=0.995, va='top')
    order = sorted(range(len(labels)), key=lambda i: (_LEGEND_FIRST.get(labels[i], 9), i))
    handles, labels = [handles[i] for i in order], [labels[i] for i in order]
    if handles:
        fig.legend(handles, labels, loc='lower center', bbox_to_anchor=(0.5, 0.0),
                   ncols=min(len(labels), 6), fontsize=8, frameon=False)
    for ax in axes:
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.5)
        ax.xaxis.label.set_size(8)
        ax.yaxis.label.set_size(8)
    return fig


def _states_figure(data, grid, observers, colors, title):
    fig, axes = _new_figure(3, 2, FIGSIZE_GRID)
    idx = list(MEASURED_INDICES)
    ref = grid.select(data.reference, idx)
    tru = grid.select(data.truth, idx)
    est = {n: grid.select(data.estimates[n], idx) for n in observers}
    for j, (ax, name) in enumerate(zip(axes, MEASURED_NAMES)):
        if len(ref[j][0]):
            ax.plot(*ref[j], '--', color='tab:red', lw=0.9, label=REFERENCE_LABEL, zorder=2)
        for n in observers:
            ax.plot(*est[n][j], color=colors[n], lw=0.8, label=n, zorder=3)
        if len(tru[j][0]):
            ax.plot(*tru[j], color='black', lw=0.9, label=TRUTH_LABEL, zorder=4)
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel(f'{name} ({unit(name)})')
    return _finish(fig, axes, title('states (truth, reference, estimates)'),
                   empty_note='no data recorded')


def _controls_figure(data, grid, title):
    fig, axes = _new_figure(2, 2, (9.0, 5.5))
    u = grid.select(data.control, range(4))
    for j, (ax, name) in enumerate(zip(axes, CONTROL_NAMES)):
        if len(u[j][0]):
            ax.plot(*u[j], color='tab:blue', lw=0.8, label='commanded')
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel(f'{name} ({CONTROL_UNITS[name]})')
    return _finish(fig, axes, title('control inputs U1..U4 (/quad/control)'),
                   empty_note='no /quad/control recorded')


def _errors_figure(data, grid, observers, colors, title):
    fig, axes = _new_figure(3, 2, FIGSIZE_GRID)
    idx = list(MEASURED_INDICES)
    truth = Series.of(data.truth)
    rows = {n: mse_row(truth, data.estimates[n], MEASURED_INDICES) for n in observers}
    err = {}
    for n in observers:
        est = Series.of(data.estimates[n])
        stamps, it, ie = np.intersect1d(truth.stamps, est.stamps, assume_unique=True,
                                        return_indices=True)
        if not len(stamps):
            err[n] = grid.lines(stamps, np.zeros((0, len(idx))))
            continue
        e = truth.array[it][:, idx] - est.array[ie][:, idx]
        for j, name in enumerate(MEASURED_NAMES):
            if name in ANGLE_NAMES and len(e):
                e[:, j] = wrap_angle_error(e[:, j])
        err[n] = grid.lines(stamps, e)
    for j, (ax, name) in enumerate(zip(axes, MEASURED_NAMES)):
        ax.axhline(0.0, color='0.6', lw=0.5)
        for n in observers:
            t, e = err[n][j]
            if len(t):
                ax.plot(t, e, color=colors[n], lw=0.8, label=n)
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel(f'{name} error ({unit(name)})')
        mses = [f'{n} {rows[n][name]:.2e}' for n in observers if rows[n] is not None]
        if mses:
            ax.set_title(f"MSE ({unit(name)}²): " + ', '.join(mses), fontsize=7)
    note = 'no truth recorded' if not data.truth else 'no observer estimates in this bag'
    return _finish(fig, axes, title('estimation error (truth - estimate, angles wrapped)'),
                   empty_note=note)


def _measurement_figure(data, grid, title):
    fig, axes = _new_figure(3, 2, FIGSIZE_GRID)
    idx = list(MEASURED_INDICES)
    m = grid.select(data.measurement, range(6))
    tru = grid.select(data.truth, idx)
    for j, (ax, name) in enumerate(zip(axes, MEASURED_NAMES)):
        if len(m[j][0]):
            ax.plot(*m[j], color='0.55', lw=0.6, label=MEASUREMENT_LABEL, zorder=2)
        if len(tru[j][0]):
            ax.plot(*tru[j], color='black', lw=0.9, label=TRUTH_LABEL, zorder=3)
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel(f'{name} ({unit(name)})')
    return _finish(fig, axes, title('measurement (held sensor noise) and truth'),
                   empty_note='no data recorded')


def build_figures(data: FlightData, max_points: int = DEFAULT_MAX_POINTS) -> dict:
    """{name: matplotlib Figure} for FIGURE_NAMES, from decoded flight data."""
    grid = _Grid(data, max_points)
    observers = _observers(data)
    colors = _colors(observers)
    rate_hz = (((data.run or {}).get('config') or {}).get('run') or {}).get('rate_hz')
    title = _title_maker(data, grid.every, rate_hz)
    return {'states': _states_figure(data, grid, observers, colors, title),
            'controls': _controls_figure(data, grid, title),
            'errors': _errors_figure(data, grid, observers, colors, title),
            'measurement': _measurement_figure(data, grid, title)}


def plot_flight(data: FlightData, out_dir, max_points: int = DEFAULT_MAX_POINTS) -> list[Path]:
    """Writes OUT_DIR/<name>.png for FIGURE_NAMES; returns the paths in that order."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in build_figures(data, max_points).items():
        path = out_dir / f'{name}.png'
        fig.savefig(path, format='png', dpi=DPI, metadata=_PNG_METADATA)
        paths.append(path)
    return paths


def plot_bag(bag_path, out_dir=None, max_points: int = DEFAULT_MAX_POINTS) -> list[Path]:
    """The figures of one bag as PNG files (see the module docstring); returns their paths.

    bag_path: a rosbag2 directory (or its .mcap). out_dir: default `default_out_dir(bag)`
    (RUN/plots for RUN/flight). Raises flightdata.ScoreError if bag_path is not a readable bag.
    """
    data = FlightData.load(bag_path)     # the data write_run_scores just read, if it did
    return plot_flight(data, default_out_dir(bag_path) if out_dir is None else out_dir,
                       max_points)


def figure_spec(fig) -> dict:
    """What a figure shows: title, size, legend entries, and per axes the labels and lines.

    lines: {label: (t array, y array)} of every labelled line (the plotted data itself).
    """
    legend = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    axes = []
    for ax in fig.axes:
        lines = {ln.get_label(): (np.asarray(ln.get_xdata(), float),
                                  np.asarray(ln.get_ydata(), float))
                 for ln in ax.lines if not ln.get_label().startswith('_')}
        axes.append({'title': ax.get_title(), 'xlabel': ax.get_xlabel(),
                     'ylabel': ax.get_ylabel(), 'lines': lines})
    w, h = fig.get_size_inches() * fig.dpi
    return {'title': fig.get_suptitle(), 'legend': legend, 'axes': axes,
            'size_px': (int(round(w)), int(round(h)))}


def figure_specs(bag_path, max_points: int = DEFAULT_MAX_POINTS) -> dict:
    """{name: figure_spec} of the figures plot_bag would write for this bag (no files)."""
    return {name: figure_spec(fig)
            for name, fig in build_figures(FlightData(bag_path), max_points).items()}
