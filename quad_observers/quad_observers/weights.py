"""Weights files of the neural observers (written by `quad train`, read by the observers).

One JSON file (exact: floats are written with repr, which round-trips) holding metadata and
one entry per trained network, keyed '<kind>/<input_set>/<model_prior>':

    {"format": "quadsitl-nn-weights/1", "software_version": ..., "recipe": {...},
     "data": {"case": ..., "seeds": [...], "target": ..., "error_inputs": ..., ...},
     "networks": {"mlnn/paper/none": {"sizes": [...], "inputs": [...], "outputs": [...],
                  "input_mean": [...], "input_scale": [...],
                  "layers": [{"W": [[...]], "b": [...]}, ...], "fit": {...}}, ...}}

The output layer is in physical units (the output normalisation of training is folded into
W_L, b_L), so g_hat = W_L z_{L-1} + b_L is an acceleration as in eq. (10).
`weights: shipped` names the file made by `quad train` that ships in this package.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .nn import Layer, Network

FORMAT = 'quadsitl-nn-weights/1'
SHIPPED = 'shipped'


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


def read_weights_file(path) -> dict:
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f'weights file not found: {path} (make one with `quad train`)') from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f'weights file {path} is not a quadsitl weights file: {exc}') from None
    if not isinstance(doc, dict) or doc.get('format') != FORMAT:
        raise ValueError(f'weights file {path}: format is not {FORMAT!r}')
    return doc


def load_network(source: str, entry_key: str, expected_sha256: str | None = None) -> LoadedNetwork:
    """The network `entry_key` from a weights file (a path, or 'shipped')."""
    path = resolve_path(source)
    if not path.exists():
        raise ValueError(f'weights file not found: {path} (make one with `quad train`)')
    sha = file_sha256(path)
    if expected_sha256 and sha != expected_sha256:
        raise ValueError(f'weights file {path} has sha256 {sha}, the configuration recorded '
                         f'{expected_sha256}: the file changed since the run was configured')
    doc = read_weights_file(path)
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


def network_entry(network: Network, input_mean, input_scale, inputs, outputs, fit: dict) -> dict:
    return {'sizes': network.sizes, 'inputs': list(inputs), 'outputs': list(outputs),
            'input_mean': [float(v) for v in input_mean],
            'input_scale': [float(v) for v in input_scale],
            'layers': [{'W': layer.W.tolist(), 'b': layer.b.tolist()}
                       for layer in network.layers],
            'fit': fit}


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
