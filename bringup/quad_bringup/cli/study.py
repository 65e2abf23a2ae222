"""`quad study`: the observer study, cases x seeds x feedback, summary tables
(docs/protocol.md "Command line"; the study: quad_bringup.evaluate.study, its output:
docs/study.md, docs/results.md)."""
from __future__ import annotations

import sys
from pathlib import Path

from ..config import ConfigError


def add_parser(sub) -> None:
    study = sub.add_parser('study', help='the observer study: cases x seeds x feedback, '
                                         'summary tables')
    study.add_argument('--out', default='study', help='output folder (default: study)')
    study.add_argument('--seeds', help='e.g. 1-5 or 1,3,5 (default 1-5; with --tuned the '
                                       'held-out seeds 101-120)')
    study.add_argument('--tuned', nargs='+', metavar='FILE',
                       help='quad tune overlays: each observer tuned against its default, '
                            'open loop and feeding, paired statistics (docs/tuning.md)')
    study.add_argument('--wind-gains', metavar='G,G,...',
                       help='with --tuned: the disturbance sweep, Table 4 of the tuned '
                            'observers at each gust gain plant.wind.gain (1/s), e.g. '
                            '1,0.3,0.1,0.03,0 (evaluate/disturbance.py)')
    study.add_argument('--ablation', action='store_true',
                       help='the MLNN ablation at equal poles (network, training, adaptation, '
                            'the noise floor; default seeds 101-120; the issue\'s size is '
                            '--duration 50; evaluate/ablation.py, docs/ablation.md)')
    study.add_argument('--cases', help='with --ablation: e.g. A,B (default A,B,C)')
    study.add_argument('--set', action='append', metavar='KEY=VALUE',
                       help='with --ablation: set one configuration key of the flights')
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
    out = Path(args.out)
    if args.ablation or args.cases or args.set:
        from ..evaluate import ablation
        if not args.ablation:
            raise ConfigError('--cases and --set are options of --ablation')
        return ablation.run_cli(args)
    if args.wind_gains is not None:
        from ..evaluate import disturbance_report
        return disturbance_report.run_cli(args)
    if args.tuned:
        from ..evaluate import tuned_study
        if args.bag:
            raise ConfigError('--tuned flights are scored without bags (--bag is for the '
                              'standard study)')
        seeds = parse_seeds(args.seeds or tuned_study.TUNED_SEEDS)
        study = tuned_study.run_tuned_study(args.tuned, seeds, args.duration, out, args.workers,
                                            scheduler=args.scheduler,
                                            show_progress=not args.quiet)
        print(tuned_study.markdown(study))
    else:
        seeds = parse_seeds(args.seeds or '1-5')
        study = run_study(seeds, args.duration, out, args.workers, scheduler=args.scheduler,
                          bag=args.bag, show_progress=not args.quiet)
        print(markdown(study['summary']))
    print(f"quad study: {len(study['flights'])} flights, {len(study['failures'])} failed "
          f'-> {out}', file=sys.stderr)
    for failure in study['failures']:
        print(f"  failed: {failure['name']}: {failure['error']}", file=sys.stderr)
    return 1 if study['failures'] else 0
