"""`quad plot`: the paper's Figures 4-7 for one flight; plot_flight also plots the run of
`quad fly` and `quad replay` (docs/protocol.md "Command line"). `--learning [NAME]`: instead,
what a neural observer's network learned (docs/learning.md): RUN/plots/NAME-learning.png
and NAME-learning.json."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    plot = sub.add_parser('plot', help="the paper's figures 4-7 for one flight (PNG)")
    plot.add_argument('bag', metavar='BAG')
    plot.add_argument('--out', help='folder for the PNGs (default: RUN/plots)')
    plot.add_argument('--learning', nargs='?', const='mlnn', default=None, metavar='NAME',
                      help='instead of figures 4-7: the network output of the neural observer '
                           'NAME (default mlnn) against the true residual acceleration, '
                           'NAME-learning.png and NAME-learning.json (docs/learning.md)')
    plot.set_defaults(func=run)


def plot_flight(bag, out_dir) -> list:
    """The flight's figures; a plotting problem is reported, never fatal to a flight."""
    from ..evaluate.plot import plot_bag
    from ..evaluate.flightdata import ScoreError
    try:
        paths = plot_bag(bag, out_dir)
    except ScoreError as exc:
        print(f'quad: no plots: {exc}', file=sys.stderr)
        return []
    print(f'plots: {", ".join(str(p) for p in paths)}', file=sys.stderr)
    return paths


def plot_learning(bag, name, out_dir) -> list:
    """The learning figure and metrics of observer `name`; a problem is reported (exit 2)."""
    from ..evaluate.learning import bag_of, plot_learning as write
    from ..evaluate.flightdata import ScoreError
    try:
        paths = write(bag_of(bag), name, out_dir)
    except (ScoreError, ValueError) as exc:
        print(f'quad: no learning plot: {exc}', file=sys.stderr)
        return []
    print(f'plots: {", ".join(str(p) for p in paths)}', file=sys.stderr)
    return paths


def run(args) -> int:
    from ..evaluate.plot import default_out_dir
    if getattr(args, 'learning', None):
        from ..evaluate.learning import bag_of
        bag = bag_of(Path(args.bag))
        out = Path(args.out) if args.out else default_out_dir(bag)
        return 0 if plot_learning(bag, args.learning, out) else 2
    out = Path(args.out) if args.out else default_out_dir(Path(args.bag))
    return 0 if plot_flight(args.bag, out) else 2
