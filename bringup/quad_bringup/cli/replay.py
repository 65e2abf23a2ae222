"""`quad replay`: a flight's measurements and controls into observer nodes, re-recorded and
scored (docs/protocol.md "Command line")."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..config import ConfigError, resolve
from .common import EXIT_OUTCOME
from .plot import plot_flight


def add_parser(sub) -> None:
    replay = sub.add_parser('replay', help="replay a flight's measurements and controls into "
                                           'observer nodes, record and score')
    replay.add_argument('bag', metavar='BAG')
    replay.add_argument('--observers', help='comma-separated observer names (default: those '
                                            'that flew)')
    replay.add_argument('--set', action='append', metavar='KEY=VALUE',
                        help='retune: set one configuration key, e.g. smo.k2=[1,1,1,1,1,1]')
    replay.add_argument('--out', help='run folder (default runs/<timestamp>)')
    replay.add_argument('--quiet', action='store_true')
    replay.set_defaults(func=run)


def replay_config(bag, observers: str | None, sets=()) -> dict:
    """The source bag's configuration, set to replay it into `observers` (default: the
    observers that flew, the truth oracle left out)."""
    from ..record.bag import BagError, open_bag
    from ..record.player_node import load_source
    from ..evaluate.flightdata import ScoreError
    bag = Path(bag).resolve()
    try:
        meta = open_bag(bag).metadata('quad_run')
    except BagError as exc:
        raise ScoreError(str(exc)) from None
    if not meta or 'config' not in meta:
        raise ScoreError(f'{bag}: no quad_run metadata (not a quadsitl flight): cannot replay')
    try:
        stored = json.loads(meta['config'])['config']
        recorded = list(stored['run']['observers'])
        rate = float(stored['run']['rate_hz'])
    except (ValueError, KeyError, TypeError) as exc:
        raise ScoreError(f'{bag}: the quad_run record is not a run configuration '
                         f'({type(exc).__name__}: {exc}): cannot replay') from None
    controlled = [a for a in sets if a.split('=', 1)[0].strip() in
                  ('run.observers', 'run.duration_s', 'run.mode', 'run.replay_source',
                   'run.truth_oracle')]
    if controlled:
        raise ConfigError(f'quad replay sets {controlled[0].split("=")[0]} itself; use '
                          f'--observers to choose the observers')
    names = [n.strip() for n in observers.split(',') if n.strip()] if observers else recorded
    _, steps, _ = load_source(bag, rate)
    if steps == 0:
        raise ScoreError(f'{bag}: no complete step to replay')
    overrides = dict(observers=[n for n in names if n != 'truth'],
                     truth_oracle='truth' in names, replay_source=str(bag), mode='lockstep',
                     duration_s=steps / rate)
    return resolve(None, list(sets), base=stored, **overrides)


def warn_live_changes(bag) -> None:
    """The replayed observers start from the bag's configuration at its start and take no
    live changes: say so when the bag has some (`quad_bringup.evaluate.rerun` re-flies a
    bag with its schedule, in process)."""
    from ..evaluate.rerun import schedule_of
    from ..evaluate.flightdata import ScoreError
    try:
        schedule = schedule_of(Path(bag))
    except (ScoreError, OSError):
        return
    if schedule:
        changes = ', '.join(f'{node} at step {k}' for k, node, _ in schedule)
        print(f'quad replay: warning: the flight had live parameter changes ({changes}); the '
              'replay runs every observer with the configuration at the start, without them '
              '(re-fly with the changes: quad_bringup.evaluate.rerun)', file=sys.stderr)


def run(args) -> int:
    from ..launch.launcher import launch
    from ..evaluate.flightdata import ScoreError
    from ..evaluate.score import format_table
    try:
        cfg = replay_config(args.bag, args.observers, args.set or [])
    except ScoreError as exc:
        print(f'quad replay: {exc}', file=sys.stderr)
        return 1
    from ..runinfo import default_run_folder
    out = Path(args.out) if args.out else default_run_folder()
    warn_live_changes(args.bag)
    print(f"quad replay: {args.bag} into {cfg['run']['observers']} -> {out}", file=sys.stderr)
    result = launch(cfg, out, show_progress=not args.quiet)
    score_path = out / 'score.json'
    if score_path.exists():
        print(format_table(json.loads(score_path.read_text())))
        plot_flight(out / 'flight', out / 'plots')
    return EXIT_OUTCOME.get(result.outcome, 4)
