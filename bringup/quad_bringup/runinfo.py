"""What identifies a run and the software that made it: one place for both.

`software_version()` is the installed quad_bringup version (package.xml's, through setup.py);
`run_metadata(cfg)` is what a bag stores as its `quad_run` record (docs/protocol.md
"The bag"), written alike by the recorder and the in-process engine.
"""
from __future__ import annotations

import datetime as _dt
from pathlib import Path

from quad_msgs_py.graph import active_observers

from .config import config_hash


def software_version() -> str:
    from importlib.metadata import version
    try:
        return version('quad_bringup')
    except Exception:  # noqa: BLE001 - not installed: still a useful answer
        return 'unknown'


def run_metadata(cfg: dict) -> dict:
    """What the bag stores as `quad_run`: the resolved configuration and its context."""
    weights = {name: {'file': cfg[name]['weights'], 'sha256': cfg[name]['weights_sha256']}
               for name in active_observers(cfg)
               if cfg.get(name, {}).get('weights_sha256')}
    return {'config': cfg, 'case': cfg['run']['case'], 'seed': cfg['run']['seed'],
            'observers': active_observers(cfg), 'config_sha256': config_hash(cfg),
            'software_version': software_version(), 'weights': weights}


def quad_run_record(metadata: dict) -> dict:
    """The bag's `quad_run` metadata record for run_metadata(cfg): what the recorder and the
    in-process engine write and what scoring in memory reads as if from a bag."""
    import json
    return {'config': json.dumps(metadata, sort_keys=True)}


def default_run_folder() -> Path:
    """runs/<timestamp>, the run folder of `quad fly` and `quad replay` without --out (and
    of quad_bringup.api.fly without out)."""
    return Path('runs') / _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f')
