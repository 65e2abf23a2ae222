"""`quad tune NAME`: a budgeted hyper-parameter search for one observer (docs/tuning.md,
docs/protocol.md "Command line")."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def add_parser(sub) -> None:
    from ..evaluate.tune import DEFAULT_BATCH, DEFAULT_TUNING_SEEDS
    tune = sub.add_parser('tune', help="tune one observer's declared search space (Optuna TPE "
                                       'on the Dask sweep engine)')
    tune.add_argument('name', metavar='NAME', help='observer name (built-in or a user class '
                                                   'registered with --set run.observer_classes.NAME=MODULE:CLASS)')
    tune.add_argument('--trials', type=int, default=40, help='trial budget (default 40)')
    tune.add_argument('--seed', type=int, default=0, help="the sampler's seed (default 0)")
    tune.add_argument('--cases', default='A,B,C', help='comma-separated cases (default A,B,C)')
    tune.add_argument('--tuning-seeds', default=DEFAULT_TUNING_SEEDS,
                      help='flight seeds from the reserved tuning range [2,000,000, 3,000,000) '
                           f'(default {DEFAULT_TUNING_SEEDS})')
    tune.add_argument('--duration', type=float, default=20.0, help='flight length (s, default 20)')
    tune.add_argument('--closed-loop', action='store_true',
                      help='NAME feeds the controller; objective: tracking RMSE')
    tune.add_argument('--batch', type=int, default=DEFAULT_BATCH,
                      help=f'trials asked at once (default {DEFAULT_BATCH}; the result depends on '
                           'it, not on the workers)')
    tune.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                      help='local cluster size (default: one per core)')
    tune.add_argument('--scheduler', help='address of an existing Dask scheduler')
    tune.add_argument('--config', help='named configuration or YAML file (overlay on default)')
    tune.add_argument('--set', action='append', metavar='KEY=VALUE',
                      help='set one configuration key of the flights')
    tune.add_argument('--out', help='overlay file (default tuned/NAME.yaml)')
    tune.add_argument('--no-retrain', action='store_true',
                      help='a neural observer keeps its configured weights at the best setting '
                           '(default: retrain them there, docs/tuning.md)')
    tune.add_argument('--quiet', action='store_true', help='no progress line')
    tune.set_defaults(func=run)


def run(args) -> int:
    from ..evaluate.sweep import parse_seeds
    from ..evaluate.tune import TuneSetup, retrain_best, run_tune, write_outputs
    cases = [c.strip() for c in args.cases.split(',') if c.strip()]
    setup = TuneSetup(args.name, cases, parse_seeds(args.tuning_seeds), args.duration,
                      closed_loop=args.closed_loop, config=args.config, sets=args.set or ())
    out = Path(args.out or Path('tuned') / f'{args.name}.yaml')
    print(f'quad tune {args.name}: {len(setup.dimensions)} dimensions, {args.trials} trials of '
          f'{len(setup.flights)} flights ({",".join(cases)} x seeds {setup.seeds}, '
          f'{args.duration:g} s) on {args.scheduler or f"a local cluster of {args.workers} workers (127.0.0.1)"}',
          file=sys.stderr)
    record = run_tune(setup, args.trials, args.seed, args.workers, args.scheduler, args.batch,
                      show_progress=not args.quiet)
    if not args.no_retrain:
        retrained = retrain_best(setup, record, out, args.workers, args.scheduler,
                                 log=lambda text: print(text, file=sys.stderr))
        if retrained:
            print(f'quad tune {args.name}: weights retrained at the best setting: objective '
                  f'{retrained["value"]:.6g} (configured weights reused: '
                  f'{retrained["reused_value"]:.6g})', file=sys.stderr)
    files = write_outputs(record, out)
    default = record['default']
    print(f'best {record["best"]["value"]:.6g} at trial {record["best"]["trial"]}'
          + (f' (configured setting {default["value"]:.6g})' if default else '')
          + f'; {record["wall_s"]:.0f} s')
    for key in ('overlay', 'trials', 'record', 'plot', 'weights'):
        if key in files:
            print(f'  {key}: {files[key]}')
    return 0
