"""`quad train`: offline training data and back-propagation for the neural observers.

Section IV.A: the network is first trained offline on input-output data generated with the
plant, then used online with the adaptive update. Here:

- Data: case-A flights of the in-process engine (the graph's core classes), seeds from
  `training.seeds` (in [1,000,000, 2,000,000), refused as run seeds: every evaluation is out of sample),
  each with its own randomly drawn reference and wind gain (`training.excitation`) so the
  data covers more than the evaluation trajectory; flown by `training.feedback` (the SMO:
  the controls carry the chatter of observer feedback, as in use).
- Target: the true acceleration rows over one step, g_k = (v_{k+1} - v_k) / dt from the
  plant's state (wind, actuator lag and delay included), minus f_nom(x_hat_k, u_{k-1}) when
  model_prior = nominal. This is what B_M g_hat must supply for the Euler step of eq. (10)
  to follow the true rates.
- Error inputs e_y (and x_hat of the `state` input set): produced by the observer of
  eq. (10) with the configured F_M, run on the recorded measurements with g_hat equal to the
  target (teacher forcing): the inputs have the distribution a well-trained observer sees.
- Training: mean-squared error on normalised inputs and outputs, Adam back-propagation with
  seeded mini-batches; the output normalisation is folded into W_L, b_L afterwards.
- Provenance (weights file format 2): each network entry records the observer settings its
  inputs depended on (`variant_provenance`: cfg[kind]'s observer_poles and hidden_sizes, the
  variant's input set and prior, the nominal vehicle's parameters for the nominal prior,
  the data seeds); an observer configured otherwise refuses the entry
  (quad_observers.nn_observer, `weights_mismatch`).

The file is deterministic: the same configuration gives byte-identical weights files.
"""
from __future__ import annotations

import copy
import hashlib

import numpy as np

from quad_observers.nn import Network, train
from quad_observers.nn_observer import (INPUT_SETS, MODEL_PRIORS, OUTPUT_NAMES,
                                        configured_provenance, network_input,
                                        nominal_accelerations, output_error,
                                        structure_matrices)
from quad_observers.weights import network_entry, write_weights_file
from quad_plant.dynamics import MEASURED_INDICES, RATE_INDICES
from quad_plant.mixing import mix
from quad_plant.params import initial_rotor_speeds, random_stream, vehicle_params

from ..config import ConfigError
from ..runinfo import software_version
from .inprocess import fly

KINDS = ('mlnn', 'shlnn')


def training_recipe(cfg: dict, small: bool = False) -> dict:
    recipe = {k: copy.deepcopy(v) for k, v in cfg['training'].items() if k != 'small'}
    if small:
        recipe.update(copy.deepcopy(cfg['training']['small']))
    recipe['small'] = bool(small)
    for variant in list(cfg['training']['variants']) + list(recipe['variants']):
        parse_variant(variant)
    return recipe


def parse_variant(variant: str) -> tuple[str, str, str]:
    parts = str(variant).split('/')
    if len(parts) != 3 or parts[0] not in KINDS or parts[1] not in INPUT_SETS \
            or parts[2] not in MODEL_PRIORS:
        raise ConfigError(f'training.variants: {variant!r} is not KIND/INPUT_SET/PRIOR with '
                          f'KIND in {KINDS}, INPUT_SET in {sorted(INPUT_SETS)}, PRIOR in '
                          f'{MODEL_PRIORS}')
    return parts[0], parts[1], parts[2]


def data_flight_config(cfg: dict, recipe: dict, seed: int) -> dict:
    """The configuration of one data flight: case A, its own reference and wind gain."""
    flight = copy.deepcopy(cfg)
    flight['run'].update(case=recipe['case'], seed=int(seed), duration_s=recipe['duration_s'],
                         observers=[recipe['feedback']], truth_oracle=recipe['feedback'] == 'truth')
    flight['controller']['feedback'] = recipe['feedback']
    rng = random_stream(int(seed), 'excitation')
    ex = recipe['excitation']
    ref = flight['controller']['reference']
    draw = lambda key: float(rng.uniform(*ex[key]))  # noqa: E731
    ref['x_m'], ref['y_m'] = draw('xy_step_m'), draw('xy_step_m')
    ref['climb_to_m'], ref['climb_s'] = draw('climb_to_m'), draw('climb_s')
    ref['descend_to_m'] = ref['climb_to_m'] / 3.0
    ref['return_xy_at_s'] = draw('return_xy_at_s')
    flight['plant']['wind']['gain'] = draw('wind_gain')
    return flight


def one_step_accelerations(record, dt, filter_hz: float = 0.0):
    """g_k = (v_{k+1} - v_k) / dt, k = 0 .. N-2; with filter_hz > 0 low-passed (zero phase,
    2nd-order Butterworth): the observer double-integrates g_hat, so only the slow part of
    its error matters, and the fast part (gusts, actuator lag) is not predictable anyway."""
    rates = record.truth[:, list(RATE_INDICES)]
    target = (rates[1:] - rates[:-1]) / dt
    if filter_hz > 0:
        from scipy.signal import butter, filtfilt
        b, a = butter(2, filter_hz * 2.0 * dt)
        target = filtfilt(b, a, target, axis=0)
    return target


def teacher_forced(record, poles, dt, filter_hz: float = 0.0):
    """x_hat_k, e_y_k of eq. (10) with g_hat_k = the true one-step acceleration; targets g_k."""
    A, B, C, F, _ = structure_matrices(poles)
    target = one_step_accelerations(record, dt)
    n = len(target)
    x = np.zeros(12)
    x[list(MEASURED_INDICES)] = record.measurement[0]
    x_hats, errors = np.empty((n, 12)), np.empty((n, 6))
    for k in range(n):
        e = output_error(record.measurement[k], x)
        x_hats[k], errors[k] = x, e
        x = x + dt * (A @ x + B @ target[k] + F @ e)
    return x_hats, errors, (one_step_accelerations(record, dt, filter_hz) if filter_hz > 0
                            else target)


def variant_data(records, cfg, kind, input_set, prior, dt, filter_hz=0.0):
    """Raw network inputs and targets of one variant, all flights stacked."""
    section = cfg[kind]
    model = vehicle_params(cfg['vehicle'])
    hover = mix(initial_rotor_speeds(cfg), model)
    inputs, targets = [], []
    for record in records:
        x_hats, errors, target = teacher_forced(record, section['observer_poles'], dt, filter_hz)
        u_prev = np.vstack([hover, record.control[:-1]])[:len(target)]
        z = np.array([network_input(input_set, x_hats[k], u_prev[k], errors[k])
                      for k in range(len(target))])
        if prior == 'nominal':
            target = target - np.array([nominal_accelerations(x_hats[k], u_prev[k], model)
                                        for k in range(len(target))])
        inputs.append(z)
        targets.append(target)
    return np.vstack(inputs), np.vstack(targets)


def _scale(values):
    spread = values.std(axis=0)
    return np.where(spread > 1e-12, spread, 1.0)


def fold_output_normalisation(network: Network, mean, scale) -> None:
    """g = scale * (W z + b) + mean  ->  W' = diag(scale) W, b' = scale b + mean."""
    out = network.layers[-1]
    out.W = out.W * scale[:, None]
    out.b = out.b * scale + mean


def variant_provenance(cfg: dict, recipe: dict, variant: str) -> dict:
    """The `provenance` of a variant's network entry: the settings its training inputs and
    targets depended on (the poles and sizes of cfg[kind] at training time, the nominal
    model of cfg['vehicle'] for the nominal prior) and the data seeds."""
    kind, input_set, prior = parse_variant(variant)
    return configured_provenance(dict(cfg[kind], vehicle=cfg['vehicle']), input_set, prior,
                                 recipe['seeds'], recipe['validation_seeds'])


def check_variants(cfg: dict, recipe: dict) -> None:
    """Every variant's observer section builds (poles, sizes, gains) before minutes of data."""
    from quad_observers.nn_observer import NeuralLuenbergerObserver
    from quad_observers.registry import observer_config
    for variant in recipe['variants']:
        kind, input_set, prior = parse_variant(variant)
        section = dict(observer_config(cfg, kind), input_set=input_set, model_prior=prior,
                       weights='none')
        try:
            NeuralLuenbergerObserver(section, 1.0 / float(cfg['run']['rate_hz']))
        except (ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f'training variant {variant}: {exc}') from None


def run_training(cfg: dict, small: bool = False, log=print) -> dict:
    """Generate the data, train every variant; returns the weights document."""
    recipe = training_recipe(cfg, small)
    check_variants(cfg, recipe)
    dt = 1.0 / float(cfg['run']['rate_hz'])
    flights = {}
    for seed in list(recipe['seeds']) + list(recipe['validation_seeds']):
        record = fly(data_flight_config(cfg, recipe, seed))
        if record.outcome != 'completed':
            raise RuntimeError(f'training flight seed {seed} {record.outcome}: {record.reason}')
        flights[int(seed)] = record
        log(f'quad train: data flight seed {seed}: {len(record.t)} samples')
    train_records = [flights[int(s)] for s in recipe['seeds']]
    val_records = [flights[int(s)] for s in recipe['validation_seeds']]
    networks, data_digest = {}, hashlib.sha256()
    for variant in recipe['variants']:
        network, z_mean, z_scale, fit, digest = train_variant(
            cfg, recipe, variant, train_records, val_records, dt, log)
        data_digest.update(digest)
        kind, input_set, prior = parse_variant(variant)
        networks[variant] = network_entry(network, z_mean, z_scale, INPUT_SETS[input_set],
                                          OUTPUT_NAMES, fit,
                                          variant_provenance(cfg, recipe, variant))
        log(f'quad train: {variant}: {network.parameter_count} parameters, validation R^2 '
            + ', '.join(f'{n} {r:.3f}' for n, r in zip(OUTPUT_NAMES, fit['validation_r2'])))
    return {
        'software_version': software_version(),
        'recipe': recipe,
        'data': {
            'case': recipe['case'], 'seeds': list(recipe['seeds']),
            'validation_seeds': list(recipe['validation_seeds']),
            'duration_s': recipe['duration_s'], 'rate_hz': cfg['run']['rate_hz'],
            'feedback': recipe['feedback'],
            'target': 'true one-step acceleration rows (v_{k+1} - v_k)/dt of the plant state '
                      '(minus f_nom(x_hat, u) for model_prior nominal)',
            'error_inputs': 'observer of eq. (10) with the configured F_M, g_hat = target '
                            '(teacher forcing), on the recorded noisy measurements',
            'samples': int(sum(len(r.t) - 1 for r in train_records)),
            'sha256': data_digest.hexdigest(),
        },
        'networks': networks,
    }


def train_variant(cfg, recipe, variant, train_records, val_records, dt, log):
    """Round 0 on teacher-forced inputs, then `closed_loop_rounds` rounds that add the inputs
    the observer itself produces with the current network in the loop (data aggregation:
    the training inputs come to match what the deployed observer feeds its network)."""
    kind, input_set, prior = parse_variant(variant)
    section = dict(cfg[kind], input_set=input_set, model_prior=prior, adapt=False)
    cfg_variant = dict(cfg, **{kind: section})
    filter_hz = float(recipe['target_filter_hz'])
    z, g = variant_data(train_records, cfg_variant, kind, input_set, prior, dt, filter_hz)
    z_val, g_val = variant_data(val_records, cfg_variant, kind, input_set, prior, dt, filter_hz)
    z_mean, z_scale = z.mean(axis=0), _scale(z)
    g_mean, g_scale = g.mean(axis=0), _scale(g)
    sizes = [z.shape[1]] + list(section['hidden_sizes']) + [6]
    network = Network.random(sizes, random_stream(int(recipe['init_seed']), variant))
    batches = random_stream(int(recipe['init_seed']), f'{variant}-batches')
    digest = hashlib.sha256()
    inputs, targets = [z], [g]
    history = {'train': [], 'validation': []}
    for round_index in range(int(recipe['closed_loop_rounds']) + 1):
        if round_index:
            physical = network.copy()
            fold_output_normalisation(physical, g_mean, g_scale)
            trained = (physical, z_mean, z_scale)
            z_cl, g_cl = closed_loop_data(train_records, cfg_variant, kind, trained, dt, filter_hz)
            inputs.append(z_cl)
            targets.append(g_cl)
            z_val, g_val = closed_loop_data(val_records, cfg_variant, kind, trained, dt,
                                            filter_hz)
        z_all, g_all = np.vstack(inputs), np.vstack(targets)
        part = train(network, (z_all - z_mean) / z_scale, (g_all - g_mean) / g_scale,
                     epochs=int(recipe['epochs'] if round_index == 0 else recipe['round_epochs']),
                     batch_size=int(recipe['batch_size']),
                     learning_rate=float(recipe['learning_rate']), rng=batches,
                     validation=((z_val - z_mean) / z_scale, (g_val - g_mean) / g_scale))
        for key in history:
            history[key].extend(part[key])
        log(f'quad train: {variant} round {round_index}: {len(z_all)} samples, '
            f'validation loss {part["validation"][-1]:.4f}')
    digest.update(z_all.tobytes())
    digest.update(g_all.tobytes())
    fold_output_normalisation(network, g_mean, g_scale)
    fit = _fit_report(network, z_all, g_all, z_val, g_val, z_mean, z_scale, history)
    return network, z_mean, z_scale, fit, digest.digest()


def closed_loop_data(records, cfg_variant, kind, trained, dt, filter_hz=0.0):
    """Inputs the observer (adaptation off) produces on recorded flights with `trained`."""
    from quad_observers.nn_observer import NeuralLuenbergerObserver
    from quad_observers.registry import observer_config
    section = observer_config(cfg_variant, kind)
    model = vehicle_params(cfg_variant['vehicle'])
    hover = mix(initial_rotor_speeds(cfg_variant), model)
    inputs, targets = [], []
    for record in records:
        observer = NeuralLuenbergerObserver(section, dt, trained=trained)
        target = one_step_accelerations(record, dt, filter_hz)
        u_prev = np.vstack([hover, record.control[:-1]])
        observer.reset(record.measurement[0], u_prev[0])
        for k in range(len(target)):
            x_before = observer.x.copy()
            observer.step(record.measurement[k], u_prev[k], dt)
            inputs.append(observer.last_raw_input)
            if section['model_prior'] == 'nominal':
                targets.append(target[k] - nominal_accelerations(x_before, u_prev[k], model))
            else:
                targets.append(target[k])
    return np.array(inputs), np.array(targets)


def _fit_report(network, z, g, z_val, g_val, z_mean, z_scale, history) -> dict:
    def per_output(inputs, targets):
        out, _ = network.forward((inputs - z_mean) / z_scale)
        mse = np.mean((out - targets) ** 2, axis=0)
        r2 = 1.0 - mse / np.maximum(targets.var(axis=0), 1e-300)
        return mse.tolist(), r2.tolist()
    train_mse, train_r2 = per_output(z, g)
    val_mse, val_r2 = per_output(z_val, g_val)
    return {'train_mse': train_mse, 'train_r2': train_r2, 'validation_mse': val_mse,
            'validation_r2': val_r2, 'loss_history': history['train'],
            'validation_history': history['validation']}


def train_to_file(cfg: dict, out, small: bool = False, log=print) -> str:
    doc = run_training(cfg, small, log)
    return write_weights_file(out, doc)


def train_at_setting(cfg: dict, kind: str, section: dict, out, log=print,
                     small: bool = False) -> str:
    """Weights for one observer setting: `quad train`'s recipe on `cfg`, with the `kind`
    section (mlnn, shlnn) replaced by `section` and only the variant that section runs
    (kind/input_set/model_prior); returns the file's sha256. What `quad tune` retrains at its
    best setting and `quad study --tuned` at an overlay's."""
    cfg = copy.deepcopy(cfg)
    cfg[kind] = {k: copy.deepcopy(v) for k, v in section.items() if k in cfg[kind]}
    variant = f'{kind}/{section["input_set"]}/{section["model_prior"]}'
    parse_variant(variant)
    cfg['training']['variants'] = [variant]
    if small:
        cfg['training']['small']['variants'] = [variant]
    return train_to_file(cfg, out, small=small, log=log)


__all__ = ['run_training', 'train_at_setting', 'train_to_file']
