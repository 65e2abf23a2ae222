"""What the network learned (`quad plot BAG --learning [NAME]`, docs/learning.md): a neural
observer's network output against the residual acceleration it should supply, from a bag.

Under `model_prior: nominal` the MLNN (and SHLNN) form, at step k with y_k and u_{k-1},

    g_hat_k = f_nom(x_hat_k, u_{k-1}) + net_k

and integrate eq. (10) over [t_k, t_k+1]; f_nom is the nominal vehicle model (the
configured nominal case), so the network has to supply what that model misses in the
plant of the bag's case: other mass, inertias and rotor constants, the gust, the
actuator's delay and lag. `learning_trace` replays the observer's core offline over the
bag's measurements and controls exactly as its host steps it in lockstep (an ObserverHost,
reset at step 0 with u_{-1} = hover, then y_k with the u_{k-1} recorded), records the
network's output per step (`last_network_output`) and checks that the replayed estimates,
through the wire's odometry round trip as published, equal the bag's (`replay_max_abs_diff`;
0 for a lockstep bag: the replay is the flight's observer).

The true residual per rate channel (x, y, z, phi, theta, psi accelerations) comes from the
truth:

    residual_k = (v_{k+1} - v_k) / dt - f_nom(x_k, u_{k-1})

v the true rates, x_k the true state: the plant's true mean acceleration over the step
(everything included: the case's parameters, the applied rotor speeds, the gust, the
ground) minus the nominal model at the true state with the control the observer was given.
It is exactly the g that would make eq. (10)'s rate prediction from the true state exact,
and the target the offline training uses (engine/train.py, there at the teacher-forced
x_hat). The check, `true_acceleration_model`: the plant's own eq. (1) at t_k with the case's
parameters, the applied rotor speeds (/quad/rotor_speeds, mixed with the case's b and d)
and the held gust (/quad/wind, k_w v or k_w (v_wind - v)); over a step its trapezoid mean
agrees with the difference quotient to O(dt^2) while airborne (tests/quad_bringup/
test_learning.py, on a flight without wind and noise).

`learning_metrics`, over the airborne steps (on the ground the residual is the ground's
reaction): for consecutive windows (5 s) per channel the RMS of (network - residual) and
the RMS of the residual itself (what no network, "no learning", leaves), their means; in
the last 10 s the residual's mean against the network's (a mass error is a constant offset
in z_ddot); per channel the time from which every window's error RMS stays at or below half
the residual's (`learned_at_s`, None: not within the flight) and the network output's
linear trend (per s).

A realtime bag replays with the lockstep input rule (every y_k with the u_{k-1} recorded),
which is not what its observer did: `replay_max_abs_diff` then says by how much.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from quad_msgs_py import convert as C
from quad_msgs_py import diagnostics as D
from quad_msgs_py import topics as T
from quad_msgs_py import wire as W
from quad_observers.host import ObserverHost
from quad_observers.nn_observer import OUTPUT_NAMES, nominal_accelerations
from quad_observers.registry import load_class, observer_config
from quad_plant.dynamics import MEASURED_INDICES, RATE_INDICES, accelerations
from quad_plant.mixing import gyro_speed, mix
from quad_plant.params import initial_rotor_speeds, vehicle_params

from ..record.bag import open_bag
from .flightdata import FlightData, ScoreError
from .score import score_flight

__all__ = ['CHANNELS', 'WINDOW_S', 'FINAL_S', 'LEARNED_FRACTION', 'LearningError',
           'learning_trace', 'learning_metrics', 'bag_of', 'build_figure', 'plot_learning',
           'true_accelerations_model']

#: The rate channels, in g_hat's order.
CHANNELS = tuple(OUTPUT_NAMES)
CHANNEL_UNITS = ('m/s²', 'm/s²', 'm/s²', 'rad/s²', 'rad/s²', 'rad/s²')
WINDOW_S = 5.0
FINAL_S = 10.0
#: learned_at_s: the error RMS at most this fraction of the residual's RMS.
LEARNED_FRACTION = 0.5
FIGSIZE = (11.0, 7.5)           # 880 x 600 px at the figures' 80 dpi


class LearningError(ScoreError):
    """The bag cannot give a learning trace (no such observer, not a neural one, ...)."""


def bag_of(bag_or_run) -> Path:
    """The bag of a run folder (RUN/flight) or the bag itself (a directory or its .mcap)."""
    p = Path(bag_or_run)
    if p.is_dir() and (p / 'flight').is_dir() and not (p / 'metadata.yaml').exists():
        return p / 'flight'
    return p


def _extra_series(bag: Path, steps: np.ndarray) -> dict:
    """/quad/wind and /quad/rotor_speeds (applied) on the truth's stamps: {name: (N, n)
    array, NaN rows where none was recorded}; the first message per stamp in log-time order,
    decoded by the wire's bulk decoder (bit-identical to the per-message one)."""
    wanted = {T.WIND: ('wind', 3), T.ROTOR_SPEEDS: ('rotor_speeds', 4)}
    reader = open_bag(bag)
    got = {topic: ([], []) for topic in wanted}
    for topic, _, log_times, payloads in reader.batches(sorted(wanted)):
        if topic in got:
            got[topic][0].extend(log_times)
            got[topic][1].extend(payloads)
    out = {}
    for topic, (name, width) in wanted.items():
        rows = np.full((len(steps), width), np.nan)
        log_times, payloads = got[topic]
        if payloads:
            stamps, values = W.decode_many(T.MESSAGE_TYPES[topic], payloads)
            order = np.argsort(np.asarray(log_times, dtype=np.int64), kind='stable')
            stamps, values = stamps[order], values[order]
            _, first = np.unique(stamps, return_index=True)
            stamps, values = stamps[first], values[first]
            pos = np.searchsorted(steps, stamps)
            ok = (pos < len(steps)) & (steps[np.minimum(pos, len(steps) - 1)] == stamps)
            rows[pos[ok]] = values[ok]
        out[name] = rows
    return out


def true_accelerations_model(truth, rotor_speeds, wind, cfg: dict) -> np.ndarray:
    """The plant's eq. (1) at each t_k (N, 6): the case's parameters, the applied rotor
    speeds mixed with the case's b and d, plus the gust held over the step (plant.wind:
    k_w v_wind, or the drag k_w (v_wind - v)). Ignores the ground's reaction (the vehicle
    resting on the ground)."""
    case = cfg['run']['case']
    p = vehicle_params(cfg['vehicle'], case)
    wind_cfg = cfg['plant']['wind']
    kw = float(wind_cfg['gain']) if wind_cfg['enabled'] else 0.0
    drag = wind_cfg['injection'] == 'drag'
    out = np.full((len(truth), 6), np.nan)
    for k, (x, omega, w) in enumerate(zip(truth, rotor_speeds, wind)):
        if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(w))):
            continue
        U = mix(omega, p)
        a = list(accelerations(x, U[0], U[1], U[2], U[3], gyro_speed(omega), p))
        for i in range(3):
            a[i] += kw * (w[i] - x[2 * i + 1]) if drag else kw * w[i]
        out[k] = a
    return out


def learning_trace(bag_or_run, observer: str = 'mlnn') -> dict:
    """The network's output and the true residual per step of one flight (see the module
    docstring). bag_or_run: a bag (directory or .mcap) or a run folder (RUN/flight).

    Returns a dict: arrays over the steps k = 0..N-1 of the truth, ``t`` (N,), ``network``
    (N, 6: the network's output, clamped as used; NaN where the observer gave no estimate),
    ``residual`` (N, 6: true mean acceleration - f_nom(x_k, u_{k-1}); NaN at the last step),
    ``true_acceleration`` ((v_{k+1} - v_k)/dt), ``true_acceleration_model`` (the plant's
    eq. (1) at t_k, `true_accelerations_model`), ``nominal`` (f_nom(x_k, u_{k-1})),
    ``residual_at_estimate`` (true mean acceleration - f_nom(x_hat_k, u_{k-1}): what the
    network must add at the observer's own state), ``g_hat`` (the observer's whole g_hat),
    ``estimate`` (N, 12: the replay's, as published), ``bag_estimate`` (the bag's), ``airborne``
    (N, bool: z > 0 at t_k and t_k+1); and ``observer``, ``case``, ``seed``, ``rate_hz``,
    ``rate_scale``, ``model_prior``, ``feedback``, ``outcome``, ``tracking_rmse``,
    ``replay_max_abs_diff`` (max |replayed - bag| over the estimates both have; 0 for a
    lockstep bag), ``replay_compared`` (how many), ``events`` (the replay's host events).
    Raises LearningError (a ScoreError) if the bag lacks what it needs.
    """
    bag = bag_of(bag_or_run)
    data = FlightData.load(bag)
    cfg = (data.run or {}).get('config')
    if not isinstance(cfg, dict):
        raise LearningError(f'{bag}: no run configuration (quad_run metadata) to rebuild '
                            f'the observer from')
    if observer not in cfg:
        raise LearningError(f'{bag}: the run has no {observer!r} observer section')
    if not len(data.truth) or not len(data.measurement) or not len(data.control):
        raise LearningError(f'{bag}: needs /quad/truth, /quad/measurement and /quad/control')
    rate = float(cfg['run']['rate_hz'])
    dt = 1.0 / rate
    spec = cfg['run'].get('observer_classes', {}).get(observer, observer)
    core = load_class(spec)(observer_config(cfg, observer), dt)
    if not hasattr(core, 'last_network_output'):
        raise LearningError(f'{observer!r} ({spec}) is not a neural observer: it has no '
                            f'network output')
    hover = mix(initial_rotor_speeds(cfg), vehicle_params(cfg['vehicle']))
    host = ObserverHost(core, hover, dt, D.EVENT_KINDS,
                        max_gap_steps=cfg['run']['realtime']['max_gap_steps'])

    steps = data.truth.stamps
    n = len(steps)
    expected = np.array([C.stamp_ns(k, rate) for k in range(n)], dtype=np.int64)
    if not np.array_equal(steps, expected):
        raise LearningError(f'{bag}: the truth is not on the step grid 0..{n - 1} '
                            f'(a cut or foreign flight)')
    truth = data.truth.array
    y_of = dict(zip(data.measurement.stamps.tolist(), data.measurement.array))
    u_of = dict(zip(data.control.stamps.tolist(), data.control.array))
    model = core.model
    prior = getattr(core, 'model_prior', 'none')

    network = np.full((n, 6), np.nan)
    g_hat = np.full((n, 6), np.nan)
    x_start = np.full((n, 12), np.nan)
    u_used = np.full((n, 4), np.nan)
    estimate = np.full((n, 12), np.nan)
    events = []
    u_prev = None
    for k in range(n):
        stamp = int(steps[k])
        y = y_of.get(stamp)
        if y is None:
            break                                   # the node would wait: the replay ends
        u = host.control_for(k, u_prev)
        if u is None:
            break
        before = None if host.steps == 0 else core.x.copy()
        result = host.step(k, y, u)
        if not result.done:
            events += [(k, kind, detail) for kind, detail in result.reports()]
            break
        events += [(k, kind, detail) for kind, detail in result.reports()]
        if before is None:                          # the reset's state: y_0, rates 0
            before = np.zeros(12)
            before[list(MEASURED_INDICES)] = y
        x_start[k] = before
        u_used[k] = u
        net = core.last_network_output
        network[k] = net
        g_hat[k] = net + (nominal_accelerations(before, u, model) if prior == 'nominal'
                          else 0.0)
        if result.estimate is not None:
            estimate[k] = W.decode_odometry(W.encode_odometry(result.estimate, stamp))
        u_prev = u_of.get(stamp)

    rates = truth[:, list(RATE_INDICES)]
    true_acc = np.full((n, 6), np.nan)
    true_acc[:-1] = (rates[1:] - rates[:-1]) / dt
    nominal = np.full((n, 6), np.nan)
    at_estimate = np.full((n, 6), np.nan)
    for k in range(n):
        if np.all(np.isfinite(u_used[k])):
            nominal[k] = nominal_accelerations(truth[k], u_used[k], model)
            at_estimate[k] = nominal_accelerations(x_start[k], u_used[k], model)
    extra = _extra_series(bag, steps)
    model_acc = true_accelerations_model(truth, extra['rotor_speeds'], extra['wind'], cfg)
    airborne = np.zeros(n, bool)
    airborne[:-1] = (truth[:-1, 4] > 0) & (truth[1:, 4] > 0)

    bag_est = np.full((n, 12), np.nan)
    series = data.estimates.get(observer)
    if series is not None and len(series):
        pos = np.searchsorted(steps, series.stamps)
        ok = (pos < n) & (steps[np.minimum(pos, n - 1)] == series.stamps)
        bag_est[pos[ok]] = series.array[ok]
    both = np.all(np.isfinite(bag_est), axis=1) & np.all(np.isfinite(estimate), axis=1)
    diff = float(np.max(np.abs(bag_est[both] - estimate[both]))) if both.any() else math.nan

    score = score_flight(data)
    section = cfg[observer]
    return {
        't': steps / 1e9, 'network': network, 'residual': true_acc - nominal,
        'true_acceleration': true_acc, 'true_acceleration_model': model_acc,
        'nominal': nominal, 'residual_at_estimate': true_acc - at_estimate, 'g_hat': g_hat,
        'estimate': estimate, 'bag_estimate': bag_est, 'airborne': airborne,
        'wind': extra['wind'], 'rotor_speeds': extra['rotor_speeds'],
        'observer': observer, 'case': cfg['run']['case'], 'seed': cfg['run']['seed'],
        'rate_hz': rate, 'rate_scale': section.get('rate_scale'),
        'adapt': section.get('adapt'), 'model_prior': prior,
        'feedback': score.get('feedback'), 'outcome': score.get('outcome'),
        'tracking_rmse': score.get('tracking_rmse', {}),
        'replay_max_abs_diff': diff, 'replay_compared': int(both.sum()),
        'replayed_steps': int(np.sum(np.all(np.isfinite(network), axis=1))),
        'events': events, 'bag': str(bag),
    }


def _rms(values) -> float | None:
    return float(math.sqrt(np.mean(values ** 2))) if len(values) else None


def _mean(values) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _channel_stats(net, res) -> dict:
    return {'rms_error': {c: _rms(net[:, j] - res[:, j]) for j, c in enumerate(CHANNELS)},
            'rms_residual': {c: _rms(res[:, j]) for j, c in enumerate(CHANNELS)},
            'mean_residual': {c: _mean(res[:, j]) for j, c in enumerate(CHANNELS)},
            'mean_network': {c: _mean(net[:, j]) for j, c in enumerate(CHANNELS)}}


def learning_metrics(trace: dict, window_s: float = WINDOW_S, final_s: float = FINAL_S,
                     learned_fraction: float = LEARNED_FRACTION,
                     airborne_only: bool = True) -> dict:
    """The per-window metrics of a learning_trace (JSON-ready; see the module docstring).

    windows: [t0, t0 + window_s) from t = 0, the last one possibly shorter (``t1`` is its
    last sample's end), over the steps where both the network output and the residual
    exist and, with airborne_only, the vehicle is off the ground at both ends of the step
    (on the ground the residual is the ground's reaction: the nominal model's thrust
    acceleration while resting, impulses of hundreds of m/s^2 at a touchdown). final: the
    last final_s seconds of those steps. learned_at_s per channel: the start of the first
    full window from which every full window has rms_error <= learned_fraction *
    rms_residual > 0 (None: never). network_trend_per_s: the slope of a least-squares line
    through the network output over those steps."""
    t, net, res = trace['t'], trace['network'], trace['residual']
    ok = np.all(np.isfinite(net), axis=1) & np.all(np.isfinite(res), axis=1)
    both = int(ok.sum())
    if airborne_only and trace.get('airborne') is not None:
        ok &= trace['airborne']
    t, net, res = t[ok], net[ok], res[ok]
    dt = 1.0 / float(trace['rate_hz'])
    out = {'observer': trace['observer'], 'case': trace['case'], 'seed': trace['seed'],
           'feedback': trace['feedback'], 'outcome': trace['outcome'],
           'tracking_rmse': trace['tracking_rmse'], 'rate_scale': trace['rate_scale'],
           'adapt': trace['adapt'], 'model_prior': trace['model_prior'],
           'replay_max_abs_diff': trace['replay_max_abs_diff'],
           'replay_compared': trace['replay_compared'],
           'residual': 'true mean acceleration over the step (v_{k+1} - v_k)/dt minus '
                       'f_nom(x_k, u_{k-1}) at the true state',
           'channels': list(CHANNELS), 'units': list(CHANNEL_UNITS),
           'window_s': window_s, 'final_s': final_s, 'learned_fraction': learned_fraction,
           'airborne_only': bool(airborne_only), 'samples': int(len(t)),
           'ground_samples_left_out': both - int(len(t)), 'windows': [], 'final': None,
           'learned_at_s': {c: None for c in CHANNELS},
           'network_trend_per_s': {c: None for c in CHANNELS}}
    if not len(t):
        return out
    t_end = float(t[-1]) + dt
    index = np.floor((t + 1e-9) / window_s).astype(int)
    full = []
    for w in range(int(index[-1]) + 1):
        sel = index == w
        if not sel.any():
            continue
        t0 = w * window_s
        t1 = min((w + 1) * window_s, t_end)
        row = {'t0': t0, 't1': t1, 'samples': int(sel.sum()), **_channel_stats(net[sel], res[sel])}
        out['windows'].append(row)
        if t1 - t0 >= window_s - 1e-9:
            full.append(row)
    last = t >= t_end - final_s - 1e-9
    out['final'] = {'t0': float(t[last][0]), 't1': t_end, 'samples': int(last.sum()),
                    **_channel_stats(net[last], res[last])}
    for c in CHANNELS:
        good = [0 < row['rms_residual'][c] and
                row['rms_error'][c] <= learned_fraction * row['rms_residual'][c]
                for row in full]
        for i in range(len(full)):
            if all(good[i:]):
                out['learned_at_s'][c] = full[i]['t0']
                break
    if len(t) > 1:
        tc = t - t.mean()
        denominator = float(tc @ tc)
        for j, c in enumerate(CHANNELS):
            out['network_trend_per_s'][c] = float(tc @ (net[:, j] - net[:, j].mean())
                                                  / denominator)
    return out


def _runs(mask) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in mask."""
    edges = np.diff(np.r_[0, np.asarray(mask, np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def build_figure(trace: dict, metrics: dict | None = None, max_points: int = 2500):
    """The 6-panel figure (matplotlib Figure, Agg): per channel the true residual and the
    network output over time, each also as a 1 s running mean (the residual's over the
    airborne steps), the steps on the ground shaded; the panel title gives the last final_s
    seconds' means and RMS error against the residual's RMS. The y axes span 0.5-99.5 % of
    the airborne residual's and the network's samples (a touchdown's impulses, hundreds of
    m/s^2, would flatten everything else)."""
    from .plot import _finish, _new_figure, bucket_size, decimate
    metrics = learning_metrics(trace) if metrics is None else metrics
    fig, axes = _new_figure(3, 2, FIGSIZE)
    t = trace['t']
    n = len(t)
    every = bucket_size(n, max_points)
    positions = np.arange(n)
    window = max(1, int(round(float(trace['rate_hz']))))          # 1 s running mean
    airborne = trace.get('airborne')
    airborne = np.ones(n, bool) if airborne is None else np.asarray(airborne, bool)
    ground = _runs(~airborne[:-1]) if n > 1 else []

    def running_mean(y):
        ok = np.isfinite(y)
        s = np.convolve(np.where(ok, y, 0.0), np.ones(window), 'same')
        c = np.convolve(ok.astype(float), np.ones(window), 'same')
        with np.errstate(invalid='ignore', divide='ignore'):
            return np.where(c > 0.5 * window, s / c, np.nan)

    def line(ax, y, **style):
        keep = decimate(positions, y, every)
        ax.plot(t[keep], y[keep], **style)

    final = metrics.get('final') or {}
    for j, (ax, name, unit) in enumerate(zip(axes, CHANNELS, CHANNEL_UNITS)):
        res, net = trace['residual'][:, j], trace['network'][:, j]
        for first, last in ground:
            ax.axvspan(t[first], t[last + 1], color='tan', alpha=0.3, lw=0, zorder=1,
                       label='on the ground')
        line(ax, res, color='0.72', lw=0.5, label='true residual', zorder=2)
        line(ax, net, color='#9ecae1', lw=0.5, label='network output', zorder=3)
        line(ax, running_mean(np.where(airborne, res, np.nan)), color='black', lw=1.0,
             label='true residual (1 s mean)', zorder=4)
        line(ax, running_mean(net), color='tab:blue', lw=1.0,
             label='network output (1 s mean)', zorder=5)
        ax.set_xlabel('time (s)')
        ax.set_ylabel(f'{name} ({unit})')
        shown = np.concatenate([res[airborne & np.isfinite(res)], net[np.isfinite(net)]])
        if len(shown):
            lo, hi = np.percentile(shown, [0.5, 99.5])
            pad = 0.08 * (hi - lo)
            if hi - lo > 1e-12 * max(1.0, abs(hi)):
                ax.set_ylim(lo - pad, hi + pad)
        if final.get('samples'):
            ax.set_title(f"last {metrics['final_s']:g} s: mean residual "
                         f"{final['mean_residual'][name]:.3g}, network "
                         f"{final['mean_network'][name]:.3g}; RMS error "
                         f"{final['rms_error'][name]:.3g} (of the residual "
                         f"{final['rms_residual'][name]:.3g})", fontsize=7)
    thin = 'every sample' if every == 1 else f'min/max of {every} samples'
    learned = ', '.join(f'{c} from {v:g} s' for c, v in metrics['learned_at_s'].items()
                        if v is not None) or 'none'
    title = (f"Case {trace['case']}, seed {trace['seed']}: {trace['observer']} network output "
             f"vs the true residual a - f_nom(x, u_k-1)\n"
             f"feedback {trace['feedback']}, {trace['outcome']}; rate_scale "
             f"{trace['rate_scale']}; learned (error RMS <= {metrics['learned_fraction']:g} "
             f"residual RMS from then on): {learned}; {thin}")
    return _finish(fig, axes, title, empty_note='no data')


def plot_learning(bag_or_run, observer: str = 'mlnn', out_dir=None) -> list[Path]:
    """Writes OUT/<observer>-learning.png and OUT/<observer>-learning.json (the metrics;
    OUT default RUN/plots) for one bag; returns [png, json]."""
    import json

    from .plot import DPI, _PNG_METADATA, default_out_dir
    bag = bag_of(bag_or_run)
    trace = learning_trace(bag, observer)
    metrics = learning_metrics(trace)
    out = Path(out_dir) if out_dir is not None else default_out_dir(bag)
    out.mkdir(parents=True, exist_ok=True)
    png = out / f'{observer}-learning.png'
    build_figure(trace, metrics).savefig(png, format='png', dpi=DPI, metadata=_PNG_METADATA)
    path = out / f'{observer}-learning.json'
    path.write_text(json.dumps(metrics, indent=1, sort_keys=True) + '\n')
    return [png, path]
