"""Weights files of the neural observers (written by `quad train`, read by the observers).

One JSON file (exact: floats are written with repr, which round-trips) holding metadata and
one entry per trained network, keyed '<kind>/<input_set>/<model_prior>':

    {"format": "quadsitl-nn-weights/2", "software_version": ..., "recipe": {...},
     "data": {"case": ..., "seeds": [...], "target": ..., "error_inputs": ..., ...},
     "networks": {"mlnn/paper/none": {"sizes": [...], "inputs": [...], "outputs": [...],
                  "input_mean": [...], "input_scale": [...],
                  "layers": [{"W": [[...]], "b": [...]}, ...], "fit": {...},
                  "provenance": {...}}, ...}}

The output layer is in physical units (the output normalisation of training is folded into
W_L, b_L), so g_hat = W_L z_{L-1} + b_L is an acceleration as in eq. (10).
`weights: shipped` names the file made by `quad train` that ships in this package.

Format 2 (issue 24): each network entry records its `provenance`, the observer settings its
training inputs depended on (`provenance()`): `observer_poles` (F_M, which shapes the
teacher-forced error inputs e_y), `input_set`, `model_prior`, `hidden_sizes`,
`nominal_vehicle` (the parameters of the nominal model f_nom the target was taken relative
to, model_prior nominal; null for none) and the data's `training_seeds`,
`validation_seeds`. The observer compares the first five with its configuration at
construction (quad_observers.nn_observer, `weights_mismatch`). A format-1 file (before
provenance) is refused unless the observer accepts mismatches.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .nn import Layer, Network

FORMAT = 'quadsitl-nn-weights/2'
#: The format before provenance: read only when the observer accepts mismatches.
FORMAT_1 = 'quadsitl-nn-weights/1'
SHIPPED = 'shipped'
#: `weights: none`: small random weights (Section IV.A); `weights: zero`: every weight and
#: bias zero (g_hat = 0, or f_nom with model_prior nominal: the Luenberger observer). No file.
NONE = 'none'
ZERO = 'zero'
#: The `weights` values that name no file (anything else is a path, or `shipped`).
NO_FILE = (NONE, ZERO)
WEIGHTS_KEYWORDS = (SHIPPED, NONE, ZERO)
#: The provenance keys an observer compares with its configuration (the others describe the
#: data: training_seeds, validation_seeds).
COMPARED_PROVENANCE = ('observer_poles', 'hidden_sizes', 'input_set', 'model_prior',
                       'nominal_vehicle')


def shipped_path() -> Path:
    return Path(str(resources.files('quad_observers') / 'data' / 'weights.json'))


def resolve_path(source: str) -> Path:
    return shipped_path() if source == SHIPPED else Path(source).expanduser().resolve()


def file_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@dataclass
class LoadedNetwork:
    network: Network
    input_mean: np.ndarray
    input_scale: np.ndarray
    path: Path
    sha256: str
    entry: dict


def read_weights_file(path, allow_format_1: bool = False, name: str = 'OBSERVER') -> dict:
    """The document of a weights file of FORMAT (or FORMAT_1 if allow_format_1); ValueError
    otherwise (`name`: the observer, for the hint)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f'weights file not found: {path} (make one with `quad train`)') from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f'weights file {path} is not a quadsitl weights file: {exc}') from None
    if isinstance(doc, dict) and doc.get('format') == FORMAT_1 and not allow_format_1:
        raise ValueError(
            f'weights file {path} is of format {FORMAT_1!r}, which does not record the '
            f'observer settings its networks were trained at (provenance: observer_poles, '
            f'hidden_sizes, ...); retrain it with `ros2_ws/run quad train --out FILE` (the '
            f'shipped file: --out quad_observers/quad_observers/data/weights.json), or set '
            f'{name}.weights_mismatch: accept to load it anyway')
    if not isinstance(doc, dict) or doc.get('format') not in (FORMAT, FORMAT_1):
        raise ValueError(f'weights file {path}: format is not {FORMAT!r}')
    return doc


def load_network(source: str, entry_key: str, expected_sha256: str | None = None,
                 allow_format_1: bool = False, name: str = 'OBSERVER') -> LoadedNetwork:
    """The network `entry_key` from a weights file (a path, or 'shipped'). A FORMAT_1 file
    only if allow_format_1 (its entry has no provenance)."""
    path = resolve_path(source)
    if not path.exists():
        raise ValueError(f'weights file not found: {path} (make one with `quad train`)')
    sha = file_sha256(path)
    if expected_sha256 and sha != expected_sha256:
        raise ValueError(f'weights file {path} has sha256 {sha}, the configuration recorded '
                         f'{expected_sha256}: the file changed since the run was configured')
    doc = read_weights_file(path, allow_format_1, name)
    networks = doc.get('networks', {})
    if entry_key not in networks:
        raise ValueError(f'weights file {path} has no network {entry_key!r} '
                         f'(it has {sorted(networks)}); train it with `quad train`')
    entry = networks[entry_key]
    try:
        layers = [Layer(np.array(layer['W'], dtype=float), np.array(layer['b'], dtype=float))
                  for layer in entry['layers']]
        network = Network(layers)
        mean = np.array(entry['input_mean'], dtype=float)
        scale = np.array(entry['input_scale'], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f'weights file {path}, network {entry_key!r} is malformed: {exc}') from None
    if mean.shape != (network.sizes[0],) or scale.shape != mean.shape or np.any(scale <= 0):
        raise ValueError(f'weights file {path}, network {entry_key!r}: input normalisation does '
                         f'not match the input layer of {network.sizes[0]}')
    if not network.is_finite():
        raise ValueError(f'weights file {path}, network {entry_key!r} has non-finite weights')
    return LoadedNetwork(network, mean, scale, path, sha, entry)


def provenance(observer_poles, input_set: str, model_prior: str, hidden_sizes,
               nominal_vehicle: dict | None, training_seeds=(), validation_seeds=()) -> dict:
    """A network entry's `provenance` (module docstring), in the exact JSON form: poles as
    floats, sizes and seeds as ints, nominal_vehicle a {parameter: float} mapping (None
    unless model_prior is nominal)."""
    return {'observer_poles': [float(p) for p in observer_poles],
            'input_set': str(input_set), 'model_prior': str(model_prior),
            'hidden_sizes': [int(h) for h in hidden_sizes],
            'nominal_vehicle': (None if model_prior != 'nominal' or nominal_vehicle is None
                                else {str(k): float(v) for k, v in nominal_vehicle.items()}),
            'training_seeds': [int(s) for s in training_seeds],
            'validation_seeds': [int(s) for s in validation_seeds]}


def provenance_differences(recorded: dict | None, configured: dict) -> list[str]:
    """Where a network entry's provenance (`recorded`, None for an entry without one)
    differs from an observer's configuration (`configured`, `provenance()`'s form), one
    text per key of COMPARED_PROVENANCE: 'KEY RECORDED, the configuration has CONFIGURED'.
    Exact comparisons (the poles as floats, bit for bit)."""
    if not isinstance(recorded, dict):
        return ['an unknown setting (the entry records no provenance)']
    out = []
    for key in COMPARED_PROVENANCE:
        have, want = recorded.get(key), configured.get(key)
        if key == 'observer_poles' and isinstance(have, list):
            try:
                have = [float(p) for p in have]
            except (TypeError, ValueError):
                pass
        if have == want:
            continue
        if key == 'nominal_vehicle' and isinstance(have, dict) and isinstance(want, dict):
            fields = [k for k in sorted(set(have) | set(want)) if have.get(k) != want.get(k)]
            have = {k: have.get(k) for k in fields}
            want = {k: want.get(k) for k in fields}
        out.append(f'{key} {have}, the configuration has {want}')
    return out


def network_entry(network: Network, input_mean, input_scale, inputs, outputs, fit: dict,
                  provenance: dict) -> dict:
    """One network's entry of a weights file; `provenance` as `provenance()` makes it."""
    return {'sizes': network.sizes, 'inputs': list(inputs), 'outputs': list(outputs),
            'input_mean': [float(v) for v in input_mean],
            'input_scale': [float(v) for v in input_scale],
            'layers': [{'W': layer.W.tolist(), 'b': layer.b.tolist()}
                       for layer in network.layers],
            'fit': fit, 'provenance': dict(provenance)}


def write_weights_file(path, doc: dict) -> str:
    """Write deterministically (sorted keys, repr floats); returns the file's sha256."""
    doc = dict(doc, format=FORMAT)
    text = json.dumps(doc, sort_keys=True, indent=1) + '\n'
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + '.tmp')
    tmp.write_text(text)
    tmp.replace(path)
    return hashlib.sha256(text.encode()).hexdigest()
