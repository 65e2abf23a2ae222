"""The `quad` command (README.md "Command line")."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import sys
import uuid
from pathlib import Path

from ..config import ConfigError, resolve, to_parameter_file

EXIT_OUTCOME = {'completed': 0, 'diverged': 3, 'aborted': 4}


def _config_from_args(args, pin_weights: bool = True) -> dict:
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
    return resolve(args.config, sets, pin_weights=pin_weights, **overrides)


def _default_out() -> Path:
    return Path('runs') / _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f')


def cmd_fly(args) -> int:
    from ..launch.launcher import launch
    from ..evaluate.score import format_table
    cfg = _config_from_args(args)
    out = Path(args.out) if args.out else _default_out()
    run = cfg['run']
    print(f"quad fly: case {run['case']}, seed {run['seed']}, {run['duration_s']} s at "
          f"{run['rate_hz']} Hz, {run['mode']}, observers {run['observers']}"
          f"{' + truth' if run['truth_oracle'] else ''}, feedback "
          f"{cfg['controller']['feedback']} -> {out}", file=sys.stderr)
    result = launch(cfg, out, show_progress=not args.quiet)
    score_path = out / 'score.json'
    outcome = result.outcome
    if score_path.exists():
        score = json.loads(score_path.read_text())
        print(format_table(score))
        _plot(out / 'flight', out / 'plots')
        if outcome == 'completed' and score['outcome'] != 'completed':
            outcome = score['outcome']          # the record is incomplete (recorder lost)
            print(f'quad fly: the flight completed but the bag holds only {score["steps"]} '
                  f'steps: outcome {outcome}', file=sys.stderr)
    print(f'outcome: {result.outcome}{(" (" + result.reason + ")") if result.reason else ""}; '
          f'{result.sim_s:.2f} sim s in {result.wall_s:.2f} wall s (real-time factor '
          f'{result.real_time_factor:.2f}); run folder {out}', file=sys.stderr)
    if run['mode'] == 'realtime':
        print(f"late commands (held): {result.end_info.get('late_commands', 'unknown')}",
              file=sys.stderr)
    return EXIT_OUTCOME.get(outcome, 4)


def _plot(bag, out_dir) -> list:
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


def cmd_plot(args) -> int:
    from ..evaluate.plot import default_out_dir
    out = Path(args.out) if args.out else default_out_dir(Path(args.bag))
    return 0 if _plot(args.bag, out) else 2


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
    """One bag: its score.json; many: Table 4 side by side with mean/spread over seeds."""
    from ..evaluate.score import format_csv, format_table
    from ..evaluate.summary import (format_problem, format_summary_csv, format_summary_table,
                          score_bags, summarise)
    scores, problems = score_bags(args.bags, _parse_window(args.window))
    for problem in problems:
        print(f'quad score: {format_problem(problem)}', file=sys.stderr)
    if len(args.bags) == 1:
        for score in scores:
            score.pop('bag', None)
            if args.format == 'json':
                print(json.dumps(score, indent=1, sort_keys=True))
            elif args.format == 'csv':
                print(format_csv(score), end='')
            else:
                print(format_table(score))
    elif scores:
        summary = summarise(scores, problems)
        if args.format == 'json':
            print(json.dumps(summary, indent=1, sort_keys=True))
        elif args.format == 'csv':
            print(format_summary_csv(summary), end='')
        else:
            print(format_summary_table(summary))
    return 1 if any(not p['scored'] for p in problems) else 0


def replay_config(bag, observers: str | None, sets=()) -> dict:
    """The source bag's configuration, set to replay it into `observers` (default: the
    observers that flew, the truth oracle left out)."""
    from ..record.bag import BagError, open_bag
    from ..record.player_node import load_source
    from ..evaluate.score import ScoreError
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


def cmd_replay(args) -> int:
    from ..launch.launcher import launch
    from ..evaluate.score import ScoreError, format_table
    try:
        cfg = replay_config(args.bag, args.observers, args.set or [])
    except ScoreError as exc:
        print(f'quad replay: {exc}', file=sys.stderr)
        return 1
    out = Path(args.out) if args.out else _default_out()
    print(f"quad replay: {args.bag} into {cfg['run']['observers']} -> {out}", file=sys.stderr)
    result = launch(cfg, out, show_progress=not args.quiet)
    score_path = out / 'score.json'
    if score_path.exists():
        print(format_table(json.loads(score_path.read_text())))
        _plot(out / 'flight', out / 'plots')
    return EXIT_OUTCOME.get(result.outcome, 4)


def cmd_sweep(args) -> int:
    from ..evaluate.sweep import make_jobs, run_sweep, write_summary
    base_sets = list(args.set or [])
    if args.observers:
        base_sets.append(f'run.observers=[{args.observers}]')
    jobs = make_jobs(args, base_sets)
    out = Path(args.out)
    print(f'quad sweep: {len(jobs)} flights ({args.engine} engine) on '
          f'{args.scheduler or f"a local cluster of {args.workers} workers (127.0.0.1)"} '
          f'-> {out}', file=sys.stderr)
    sweep = run_sweep(jobs, out, args.scheduler, args.workers, show_progress=not args.quiet)
    summary = write_summary(out, sweep)
    print((out / 'table.md').read_text())
    rate = summary['throughput']['sim_s_per_wall_s']
    print(f'{len(sweep["results"])} flights, {len(sweep["failures"])} failed; '
          f'{rate:.2f} simulated s per wall s', file=sys.stderr)
    for failure in sweep['failures']:
        print(f"  failed: {failure['name']}: {failure['error']}", file=sys.stderr)
    return 1 if sweep['failures'] else 0


def live_run(run_dir) -> Path:
    """--run DIR, or the newest run folder under runs/ whose graph is live."""
    if run_dir:
        folder = Path(run_dir)
        if not (folder / 'graph.json').is_file():
            raise ConfigError(f'--run {folder}: no graph.json (not a run folder)')
        return folder
    candidates = sorted(Path('runs').glob('*/graph.json'), key=lambda p: p.stat().st_mtime,
                        reverse=True)
    for graph in candidates:
        try:
            if json.loads(graph.read_text()).get('live'):
                return graph.parent
        except (OSError, ValueError):
            continue
    raise ConfigError('no live run under runs/: give --run DIR')


def _live_graph(run_dir) -> dict:
    from ..launch.session import RemoteError
    folder = live_run(run_dir)
    graph = json.loads((folder / 'graph.json').read_text())
    if not graph.get('live'):
        raise RemoteError(f'the run in {folder} is not live')
    return graph


def _ask_graph(graph: dict, node_name: str, parameter: str, value: str, then=None):
    """Set a string parameter of a node of the live graph through its parameter service;
    RemoteError with the node's reason if refused. then(session): runs after an accepted
    request, in the same DDS session (e.g. to wait for what the graph reports)."""
    from ..launch.session import GraphSession, RemoteError
    with GraphSession(graph['domain_id'], graph.get('run_id', 'cli'), 'quad_cli') as session:
        result = session.set_parameter(node_name, parameter, value)
        if not result.successful:
            raise RemoteError(f'refused: {result.reason}')
        return then(session) if then is not None else None


def cmd_switch(args) -> int:
    """Set the running controller's `feedback` parameter through its parameter service."""
    from ..launch.session import RemoteError
    try:
        _ask_graph(_live_graph(args.run), 'controller', 'feedback', args.name)
    except RemoteError as exc:
        print(f'quad switch: {exc}', file=sys.stderr)
        return 1
    print(f'quad switch: the controller takes {args.name} at its next step')
    return 0


def cmd_observer(args) -> int:
    """`quad observer start|stop`: ask the running launcher (parameter service), then wait
    for the plant's report that the observer joined (at step k0) or left (after step k)."""
    from quad_msgs_py import sync
    from quad_msgs_py.qos import qos_for
    from quad_msgs_py import topics as T
    from std_msgs.msg import String

    from ..launch.live import REQUEST_PARAMETER, START
    from ..launch.session import RemoteError

    tool = f'quad observer {args.action}'
    spec = args.target
    if args.action == START and ':' in spec:
        if not args.name:
            print(f'{tool}: a class MODULE:CLASS needs --name NAME', file=sys.stderr)
            return 2
        name, class_spec = args.name, spec
    else:
        if args.name and args.name != spec:
            print(f'{tool}: --name is only for a class MODULE:CLASS', file=sys.stderr)
            return 2
        name, class_spec = spec, ''
    request_id = uuid.uuid4().hex[:12]
    request = json.dumps({'action': args.action, 'name': name, 'class': class_spec,
                          'set': args.set or [], 'request': request_id})
    wanted = sync.JOINED if args.action == START else sync.LEFT

    def wait_for_report(session):
        reports = []

        def on_joined(msg):
            try:
                change = sync.decode(msg, (sync.JOINED, sync.LEFT))
            except ValueError:
                return
            if change['request'] == request_id and change['action'] == wanted:
                reports.append(change)
        session.node.create_subscription(String, T.SYNC_JOINED, on_joined,
                                         qos_for(T.SYNC_JOINED))
        session.spin_until(lambda: bool(reports), args.timeout)
        return reports[0] if reports else None

    try:
        report = _ask_graph(_live_graph(args.run), 'launcher', REQUEST_PARAMETER,
                            request, wait_for_report)
    except RemoteError as exc:
        print(f'{tool}: {exc}', file=sys.stderr)
        return 1
    if report is None:
        print(f'{tool}: accepted, but the plant did not report {name} {wanted} within '
              f'{args.timeout:g} s (see the run\'s logs/{name}.log)', file=sys.stderr)
        return 1
    if wanted == sync.JOINED:
        print(f'{tool}: {name} joined at step {report["step"]}')
    else:
        print(f'{tool}: {name} left after step {report["step"]}')
    return 0


def cmd_config_show(args) -> int:
    print(to_parameter_file(_config_from_args(args)), end='')
    return 0


def cmd_train(args) -> int:
    from ..engine.train import train_to_file
    cfg = _config_from_args(args, pin_weights=False)
    out = Path(args.out)
    try:
        sha = train_to_file(cfg, out, small=args.small,
                            log=lambda text: print(text, file=sys.stderr))
    except (RuntimeError, OSError) as exc:
        print(f'quad train: {exc}; no weights file written', file=sys.stderr)
        return 1
    print(f'quad train: wrote {out} (sha256 {sha})')
    return 0


def cmd_bench(args) -> int:
    from ..evaluate.bench import main as bench_main
    return bench_main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='quad', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)

    def config_options(p, case=True):
        if case:
            p.add_argument('--case', help='parameter case of the plant (A, B, C)')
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

    plot = sub.add_parser('plot', help="the paper's figures 4-7 for one flight (PNG)")
    plot.add_argument('bag', metavar='BAG')
    plot.add_argument('--out', help='folder for the PNGs (default: RUN/plots)')
    plot.set_defaults(func=cmd_plot)

    replay = sub.add_parser('replay', help="replay a flight's measurements and controls into "
                                           'observer nodes, record and score')
    replay.add_argument('bag', metavar='BAG')
    replay.add_argument('--observers', help='comma-separated observer names (default: those '
                                            'that flew)')
    replay.add_argument('--set', action='append', metavar='KEY=VALUE',
                        help='retune: set one configuration key, e.g. smo.k2=[1,1,1,1,1,1]')
    replay.add_argument('--out', help='run folder (default runs/<timestamp>)')
    replay.add_argument('--quiet', action='store_true')
    replay.set_defaults(func=cmd_replay)

    switch = sub.add_parser('switch', help='change which observer feeds the running controller')
    switch.add_argument('name', metavar='NAME')
    switch.add_argument('--run', help='run folder (default: the newest live run under runs/)')
    switch.set_defaults(func=cmd_switch)

    observer = sub.add_parser('observer', help='start or stop an observer in the running graph')
    observer.add_argument('action', choices=('start', 'stop'))
    observer.add_argument('target', metavar='NAME|MODULE:CLASS',
                          help='a built-in observer name, or (start) a class MODULE:CLASS '
                               'importable by the launcher, with --name')
    observer.add_argument('--name', help='the new observer\'s name (ROS name), for a class')
    observer.add_argument('--set', action='append', metavar='NAME.KEY=VALUE',
                          help="start: a key of the observer's own section, e.g. lowpass.tau_s=0.3")
    observer.add_argument('--run', help='run folder (default: the newest live run under runs/)')
    observer.add_argument('--timeout', type=float, default=60.0,
                          help='wait this long (wall s) for the plant to report the join/leave')
    observer.set_defaults(func=cmd_observer)

    sweep = sub.add_parser('sweep', help='many flights on Dask, one summary')
    config_options(sweep, case=False)
    sweep.add_argument('--cases', default='A,B,C')
    sweep.add_argument('--seeds', default='1-5', help='e.g. 1-20 or 1,3,5')
    sweep.add_argument('--feedback', default='mlnn', help='comma-separated feedback observers')
    sweep.add_argument('--observers', help='comma-separated observer names')
    sweep.add_argument('--duration', type=float, help='flight length (s)')
    sweep.add_argument('--engine', choices=('graph', 'inprocess'), default='graph')
    sweep.add_argument('--scheduler', help='address of an existing Dask scheduler')
    sweep.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                       help='local cluster size (default: one per core)')
    sweep.add_argument('--shared-out', action='store_true',
                       help='workers write run folders into --out directly (a shared path)')
    sweep.add_argument('--out', default='sweep')
    sweep.add_argument('--quiet', action='store_true')
    sweep.set_defaults(func=cmd_sweep)

    train = sub.add_parser('train', help='generate training data, train the neural observers')
    config_options(train, case=False)           # training.case says which case flies
    train.add_argument('--small', action='store_true', help='a quick recipe (training.small)')
    train.add_argument('--out', default='weights.json', help='weights file to write')
    train.set_defaults(func=cmd_train)

    bench = sub.add_parser('bench', help='performance benchmarks (ratios to anchors)')
    bench.add_argument('--duration', type=float, default=10.0, help='sim seconds per graph run')
    bench.add_argument('--quick', action='store_true', help='shorter runs (smoke test)')
    bench.add_argument('--faults', action='store_true',
                       help='only the fault latencies (fallback, lockstep timeout)')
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

