"""`quad fly`: start the graph, record, score, plot, print the table (docs/protocol.md
"Command line")."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import EXIT_OUTCOME, add_config_options, config_from_args, default_run_folder
from .plot import plot_flight


def add_parser(sub) -> None:
    fly = sub.add_parser('fly', help='fly the node graph, record, score')
    add_config_options(fly)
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
    fly.set_defaults(func=run)


def run(args) -> int:
    from ..launch.launcher import launch
    from ..evaluate.score import format_table
    cfg = config_from_args(args)
    out = Path(args.out) if args.out else default_run_folder()
    run_section = cfg['run']
    print(f"quad fly: case {run_section['case']}, seed {run_section['seed']}, "
          f"{run_section['duration_s']} s at {run_section['rate_hz']} Hz, {run_section['mode']}, "
          f"observers {run_section['observers']}"
          f"{' + truth' if run_section['truth_oracle'] else ''}, feedback "
          f"{cfg['controller']['feedback']} -> {out}", file=sys.stderr)
    result = launch(cfg, out, show_progress=not args.quiet)
    score_path = out / 'score.json'
    outcome = result.outcome
    if score_path.exists():
        score = json.loads(score_path.read_text())
        print(format_table(score))
        plot_flight(out / 'flight', out / 'plots')
        if outcome == 'completed' and score['outcome'] != 'completed':
            outcome = score['outcome']          # the record is incomplete (recorder lost)
            print(f'quad fly: the flight completed but the bag holds only {score["steps"]} '
                  f'steps: outcome {outcome}', file=sys.stderr)
    print(f'outcome: {result.outcome}{(" (" + result.reason + ")") if result.reason else ""}; '
          f'{result.sim_s:.2f} sim s in {result.wall_s:.2f} wall s (real-time factor '
          f'{result.real_time_factor:.2f}); run folder {out}', file=sys.stderr)
    if run_section['mode'] == 'realtime':
        print(f"late commands (held): {result.end_info.get('late_commands', 'unknown')}",
              file=sys.stderr)
        if score_path.exists():
            plant, stale = score.get('plant', {}), score.get('stale', {})
            if 'sim_lag_ms' in plant:
                print(f"sim time behind wall: {plant['sim_lag_ms']:.1f} ms at the end, worst "
                      f"{plant['max_sim_lag_ms']:.1f} ms; {plant['slipped_steps']} steps "
                      f"slipped", file=sys.stderr)
            if stale:
                print('stale steps skipped: ' + ', '.join(
                    f"{node} {row['stale_steps']}" for node, row in stale.items()),
                    file=sys.stderr)
    return EXIT_OUTCOME.get(outcome, 4)
