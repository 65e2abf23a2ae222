"""`quad fly`: start the graph, record, score, plot, print the table (docs/protocol.md
"Command line"); `--engine inprocess`: the same flight in this process; `--foxglove [PORT]`:
a live view in the Foxglove app (docs/live-view.md). Built on quad_bringup.api.fly
(docs/api.md): the options are its keywords."""
from __future__ import annotations

import sys
from pathlib import Path

from .common import EXIT_OUTCOME, add_config_options, add_flight_options, options_from_args

# (kept in step with quad_bringup.record.live_view; not imported: the parser stays cheap)
DEFAULT_HOST = '127.0.0.1'
DEFAULT_PORT = 8765


def _port(text: str) -> int:
    import argparse
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a port number') from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f'port {port} outside 1..65535')
    return port


def add_parser(sub) -> None:
    fly = sub.add_parser('fly', help='fly the node graph, record, score')
    add_config_options(fly)
    add_flight_options(fly)
    fly.add_argument('--engine', choices=('graph', 'inprocess'), default='graph',
                     help='graph: the node graph over DDS (default); inprocess: the same '
                          'classes stepped in this process, the same numbers (lockstep, no '
                          'injected faults)')
    fly.add_argument('--no-bag', action='store_true',
                     help='in-process engine: score the flight from its messages, write no '
                          'bag (the run folder keeps score.json, table.md, the configuration)')
    fly.add_argument('--out', help='run folder (default runs/<timestamp>)')
    fly.add_argument('--quiet', action='store_true', help='no progress line')
    fly.add_argument('--foxglove', nargs='?', const=DEFAULT_PORT, type=_port, metavar='PORT',
                     help='live view: serve the recorded messages to the Foxglove app on '
                          f'ws://HOST:PORT (default port {DEFAULT_PORT}; docs/live-view.md)')
    fly.add_argument('--foxglove-host', default=DEFAULT_HOST, metavar='HOST',
                     help=f'interface of the live view (default {DEFAULT_HOST}, this machine '
                          'only; another interface exposes the flight to the network)')
    fly.set_defaults(func=run)


def run(args) -> int:
    from .. import api
    from ..evaluate.score import format_table
    from ..runinfo import default_run_folder
    cfg = api.configure(**options_from_args(args))
    out = Path(args.out) if args.out else (
        None if args.engine == 'inprocess' and args.no_bag else default_run_folder())
    run_section = cfg['run']
    print(f"quad fly: case {run_section['case']}, seed {run_section['seed']}, "
          f"{run_section['duration_s']} s at {run_section['rate_hz']} Hz, {run_section['mode']}, "
          f"observers {run_section['observers']}"
          f"{' + truth' if run_section['truth_oracle'] else ''}, feedback "
          f"{cfg['controller']['feedback']}{' (in process)' if args.engine == 'inprocess' else ''}"
          f" -> {out or 'memory'}", file=sys.stderr)
    if args.foxglove is not None:
        print(f'quad fly: live view on ws://{args.foxglove_host}:{args.foxglove} (Foxglove: '
              'Open connection -> Foxglove WebSocket; layout docs/foxglove-layout.json; '
              'docs/live-view.md)', file=sys.stderr)
    flight = api.fly(config=cfg, engine=args.engine, out=out, no_bag=args.no_bag,
                     quiet=args.quiet, foxglove=args.foxglove, foxglove_host=args.foxglove_host)
    score = flight.score()
    print(format_table(score))
    if out is not None:
        _plot(flight, out / 'plots', score)
    result = flight.launch
    if result is None:                              # in process
        print(f'outcome: {flight.outcome}{(" (" + flight.reason + ")") if flight.reason else ""}'
              f'; {score["steps"] / run_section["rate_hz"]:.2f} sim s in {flight.wall_s:.2f} '
              f'wall s{"; run folder " + str(out) if out else ""}', file=sys.stderr)
        return EXIT_OUTCOME.get(flight.outcome, 4)
    if flight.outcome != result.outcome:
        print(f'quad fly: the flight completed but the bag holds only {score["steps"]} '
              f'steps: outcome {flight.outcome}', file=sys.stderr)
    print(f'outcome: {result.outcome}{(" (" + result.reason + ")") if result.reason else ""}; '
          f'{result.sim_s:.2f} sim s in {result.wall_s:.2f} wall s (real-time factor '
          f'{result.real_time_factor:.2f}); run folder {out}', file=sys.stderr)
    if run_section['mode'] == 'realtime':
        print(f"late commands (held): {result.end_info.get('late_commands', 'unknown')}",
              file=sys.stderr)
        plant, stale = score.get('plant', {}), score.get('stale', {})
        if 'sim_lag_ms' in plant:
            print(f"sim time behind wall: {plant['sim_lag_ms']:.1f} ms at the end, worst "
                  f"{plant['max_sim_lag_ms']:.1f} ms; {plant['slipped_steps']} steps "
                  f"slipped", file=sys.stderr)
        if stale:
            print('stale steps skipped: ' + ', '.join(
                f"{node} {row['stale_steps']}" for node, row in stale.items()),
                file=sys.stderr)
    return EXIT_OUTCOME.get(flight.outcome, 4)


def _plot(flight, out_dir: Path, score: dict) -> None:
    """The flight's figures (Flight.plot); a flight with nothing to plot is said, never
    fatal to the flight."""
    if not score['steps']:
        print(f"quad: no plots: {'; '.join(score.get('problems') or ['no steps'])}",
              file=sys.stderr)
        return
    paths = flight.plot(out_dir)
    print(f'plots: {", ".join(str(p) for p in paths)}', file=sys.stderr)
