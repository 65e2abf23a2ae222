"""The `quad` command (SPEC.md "Command line")."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
from pathlib import Path

from .config import ConfigError, resolve, to_parameter_file

EXIT_OUTCOME = {'completed': 0, 'diverged': 3, 'aborted': 4}


def _config_from_args(args) -> dict:
    sets = list(args.set or [])
    if getattr(args, 'no_wind', False):
        sets.append('plant.wind.enabled=false')
    if getattr(args, 'no_noise', False):
        sets.append('plant.noise.enabled=false')
    if getattr(args, 'feedback', None):
        sets.append(f'controller.feedback={args.feedback}')
        if args.feedback == 'truth':
            sets.append('run.truth_oracle=true')
    overrides = dict(case=getattr(args, 'case', None), seed=getattr(args, 'seed', None),
                     duration_s=getattr(args, 'duration', None), rate_hz=getattr(args, 'rate', None))
    if getattr(args, 'observers', None):
        names = [n.strip() for n in args.observers.split(',') if n.strip()]
        overrides['observers'] = [n for n in names if n != 'truth']
        if 'truth' in names:
            sets.append('run.truth_oracle=true')
    if getattr(args, 'realtime', False):
        overrides['mode'] = 'realtime'
    return resolve(args.config, sets, **overrides)


def _default_out() -> Path:
    return Path('runs') / _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f')


def cmd_fly(args) -> int:
    from .launcher import launch
    from .score import format_table
    cfg = _config_from_args(args)
    out = Path(args.out) if args.out else _default_out()
    run = cfg['run']
    print(f"quad fly: case {run['case']}, seed {run['seed']}, {run['duration_s']} s at "
          f"{run['rate_hz']} Hz, {run['mode']}, observers {run['observers']}"
          f"{' + truth' if run['truth_oracle'] else ''}, feedback "
          f"{cfg['controller']['feedback']} -> {out}", file=sys.stderr)
    result = launch(cfg, out, show_progress=not args.quiet)
    score_path = out / 'score.json'
    if score_path.exists():
        print(format_table(json.loads(score_path.read_text())))
    print(f'outcome: {result.outcome}{(" (" + result.reason + ")") if result.reason else ""}; '
          f'{result.sim_s:.2f} sim s in {result.wall_s:.2f} wall s (real-time factor '
          f'{result.real_time_factor:.2f}); run folder {out}', file=sys.stderr)
    if run['mode'] == 'realtime':
        print(f"late commands (held): {result.end_info.get('late_commands', 'unknown')}",
              file=sys.stderr)
    return EXIT_OUTCOME.get(result.outcome, 4)


def _parse_window(text):
    if not text:
        return None
    try:
        a, b = text.split(':')
        window = (float(a), float(b))
    except ValueError:
        raise ConfigError(f'--window expects T0:T1 in seconds, got {text!r}') from None
    if window[1] <= window[0]:
        raise ConfigError(f'--window {text}: T1 must be after T0')
    return window


def cmd_score(args) -> int:
    from .score import ScoreError, format_csv, format_table, score_bag
    window = _parse_window(args.window)
    status = 0
    scores = []
    for bag in args.bags:
        try:
            scores.append(score_bag(bag, window))
        except ScoreError as exc:
            print(f'quad score: {bag}: {exc}', file=sys.stderr)
            status = 1
    for score in scores:
        for problem in score.get('problems', []):
            print(f'quad score: warning: {problem}', file=sys.stderr)
        if args.format == 'json':
            print(json.dumps(score, indent=1, sort_keys=True))
        elif args.format == 'csv':
            print(format_csv(score), end='')
        else:
            print(format_table(score))
    return status


def cmd_config_show(args) -> int:
    print(to_parameter_file(_config_from_args(args)), end='')
    return 0


def cmd_bench(args) -> int:
    from .bench import main as bench_main
    return bench_main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='quad', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)

    def config_options(p):
        p.add_argument('--case', choices=None, help='parameter case of the plant (A, B, C)')
        p.add_argument('--config', help='named configuration or YAML file (overlay on default)')
        p.add_argument('--set', action='append', metavar='KEY=VALUE',
                       help='set one configuration key, e.g. plant.actuator.delay_s=0.25')

    fly = sub.add_parser('fly', help='fly the node graph, record, score')
    config_options(fly)
    fly.add_argument('--seed', type=int)
    fly.add_argument('--duration', type=float, help='flight length (s)')
    fly.add_argument('--rate', type=float, help='step rate (Hz)')
    fly.add_argument('--observers', help='comma-separated observer names')
    fly.add_argument('--feedback', help='observer feeding the controller')
    fly.add_argument('--realtime', action='store_true', help='step on the wall clock')
    fly.add_argument('--no-wind', action='store_true')
    fly.add_argument('--no-noise', action='store_true')
    fly.add_argument('--out', help='run folder (default runs/<timestamp>)')
    fly.add_argument('--quiet', action='store_true', help='no progress line')
    fly.set_defaults(func=cmd_fly)

    score = sub.add_parser('score', help='score bags (Table 4 layout)')
    score.add_argument('bags', nargs='+', metavar='BAG')
    score.add_argument('--format', choices=('table', 'json', 'csv'), default='table')
    score.add_argument('--window', help='T0:T1 seconds')
    score.set_defaults(func=cmd_score)

    config = sub.add_parser('config', help='configuration tools')
    config_sub = config.add_subparsers(dest='config_command', required=True)
    show = config_sub.add_parser('show', help='the full resolved configuration')
    config_options(show)
    show.set_defaults(func=cmd_config_show)

    bench = sub.add_parser('bench', help='performance benchmarks (ratios to anchors)')
    bench.add_argument('--duration', type=float, default=10.0, help='sim seconds per graph run')
    bench.add_argument('--quick', action='store_true', help='shorter runs (smoke test)')
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'quad: configuration error: {exc}', file=sys.stderr)
        return 2
    except FileExistsError as exc:
        print(f'quad: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
