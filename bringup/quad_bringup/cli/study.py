"""`quad study`: the observer study, cases x seeds x feedback, summary tables
(docs/protocol.md "Command line"; the study: quad_bringup.evaluate.study, its output:
docs/study.md, docs/results.md)."""
from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub) -> None:
    study = sub.add_parser('study', help='the observer study: cases x seeds x feedback, '
                                         'summary tables')
    study.add_argument('--out', default='study', help='output folder (default: study)')
    study.add_argument('--seeds', default='1-5', help='e.g. 1-5 or 1,3,5')
    study.add_argument('--duration', type=float, default=100.0, help='flight length (s)')
    study.add_argument('--workers', type=int, default=2,
                       help='local cluster size (127.0.0.1; default 2)')
    study.add_argument('--scheduler', help='address of an existing Dask scheduler')
    study.add_argument('--bag', action='store_true',
                       help="write each flight's bag too (about 116 MB per 100 s flight)")
    study.add_argument('--quiet', action='store_true', help='no progress line')
    study.set_defaults(func=run)


def run(args) -> int:
    from ..evaluate.study import markdown, run_study
    from ..evaluate.sweep import parse_seeds
    seeds = parse_seeds(args.seeds)
    out = Path(args.out)
    study = run_study(seeds, args.duration, out, args.workers, scheduler=args.scheduler,
                      bag=args.bag, show_progress=not args.quiet)
    print(markdown(study['summary']))
    print(f"quad study: {len(study['flights'])} flights, {len(study['failures'])} failed "
          f'-> {out}', file=sys.stderr)
    for failure in study['failures']:
        print(f"  failed: {failure['name']}: {failure['error']}", file=sys.stderr)
    return 1 if study['failures'] else 0
