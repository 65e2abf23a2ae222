"""`quad train`: training data and offline training of the neural observers, a weights file
(docs/protocol.md "Command line")."""
from __future__ import annotations

import sys
from pathlib import Path

from .common import add_config_options, config_from_args


def add_parser(sub) -> None:
    train = sub.add_parser('train', help='generate training data, train the neural observers')
    add_config_options(train, case=False)       # training.case says which case flies
    train.add_argument('--small', action='store_true', help='a quick recipe (training.small)')
    train.add_argument('--out', default='weights.json', help='weights file to write')
    train.set_defaults(func=run)


def run(args) -> int:
    from ..engine.train import train_to_file
    cfg = config_from_args(args, pin_weights=False)
    out = Path(args.out)
    try:
        sha = train_to_file(cfg, out, small=args.small,
                            log=lambda text: print(text, file=sys.stderr))
    except (RuntimeError, OSError) as exc:
        print(f'quad train: {exc}; no weights file written', file=sys.stderr)
        return 1
    print(f'quad train: wrote {out} (sha256 {sha})')
    return 0
