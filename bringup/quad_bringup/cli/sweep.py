"""`quad sweep`: many flights (cases x seeds x feedback) on Dask, one summary
(docs/protocol.md "Command line"). Built on quad_bringup.api.sweep (docs/api.md)."""
from __future__ import annotations

import os
import sys

from .common import add_config_options


def add_parser(sub) -> None:
    sweep = sub.add_parser('sweep', help='many flights on Dask, one summary')
    add_config_options(sweep, case=False)
    sweep.add_argument('--cases', default='A,B,C')
    sweep.add_argument('--seeds', default='1-5', help='e.g. 1-20 or 1,3,5')
    sweep.add_argument('--feedback', default='mlnn', help='comma-separated feedback observers')
    sweep.add_argument('--observers', help='comma-separated observer names')
    sweep.add_argument('--duration', type=float, help='flight length (s)')
    sweep.add_argument('--engine', choices=('graph', 'inprocess'), default='graph')
    sweep.add_argument('--no-bag', action='store_true',
                       help='in-process engine: score each flight from its messages, '
                            'write no bag')
    sweep.add_argument('--scheduler', help='address of an existing Dask scheduler')
    sweep.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                       help='local cluster size (default: one per core)')
    sweep.add_argument('--shared-out', action='store_true',
                       help='workers write run folders into --out directly (a shared path)')
    sweep.add_argument('--out', default='sweep')
    sweep.add_argument('--quiet', action='store_true')
    sweep.set_defaults(func=run)


def run(args) -> int:
    from .. import api
    options = {key: getattr(args, key) for key in (
        'cases', 'seeds', 'feedback', 'engine', 'no_bag', 'out', 'shared_out', 'scheduler',
        'workers', 'quiet', 'config', 'set', 'observers', 'duration')
        if getattr(args, key) is not None and getattr(args, key) is not False}
    sweep = api.sweep(**options)
    print((sweep.out / 'table.md').read_text())
    rate = sweep.summary()['throughput']['sim_s_per_wall_s']
    print(f'{len(sweep)} flights, {len(sweep.failures)} failed; '
          f'{rate:.2f} simulated s per wall s', file=sys.stderr)
    for failure in sweep.failures:
        print(f"  failed: {failure['name']}: {failure['error']}", file=sys.stderr)
    return 1 if sweep.failures else 0
