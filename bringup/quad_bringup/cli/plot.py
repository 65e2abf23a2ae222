"""`quad plot`: the paper's Figures 4-7 for one flight; plot_flight also plots the run of
`quad fly` and `quad replay` (docs/protocol.md "Command line")."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    plot = sub.add_parser('plot', help="the paper's figures 4-7 for one flight (PNG)")
    plot.add_argument('bag', metavar='BAG')
    plot.add_argument('--out', help='folder for the PNGs (default: RUN/plots)')
    plot.set_defaults(func=run)


def plot_flight(bag, out_dir) -> list:
    """The flight's figures; a plotting problem is reported, never fatal to a flight."""
    from ..evaluate.plot import plot_bag
    from ..evaluate.score import ScoreError
    try:
        paths = plot_bag(bag, out_dir)
    except ScoreError as exc:
        print(f'quad: no plots: {exc}', file=sys.stderr)
        return []
    print(f'plots: {", ".join(str(p) for p in paths)}', file=sys.stderr)
    return paths


def run(args) -> int:
    from ..evaluate.plot import default_out_dir
    out = Path(args.out) if args.out else default_out_dir(Path(args.bag))
    return 0 if plot_flight(args.bag, out) else 2
