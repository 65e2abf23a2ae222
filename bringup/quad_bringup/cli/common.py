"""What several verbs of `quad` share: the configuration options and the configuration they
resolve to, the default run folder, the exit codes of a flight's outcome, and the live run a
runtime change is sent to (docs/protocol.md "Command line")."""
from __future__ import annotations

import datetime as _dt
import json
import sys
from pathlib import Path

from ..config import ConfigError, resolve

EXIT_OUTCOME = {'completed': 0, 'diverged': 3, 'aborted': 4}


def add_config_options(parser, case: bool = True) -> None:
    """--case (unless case=False), --config and --set, as every configuring verb takes them."""
    if case:
        parser.add_argument('--case', help='parameter case of the plant (A, B, C)')
    parser.add_argument('--config', help='named configuration or YAML file (overlay on default)')
    parser.add_argument('--set', action='append', metavar='KEY=VALUE',
                        help='set one configuration key, e.g. plant.actuator.delay_s=0.25')


def add_flight_options(parser) -> None:
    """What configures one flight beyond add_config_options (`quad fly`, `quad config
    resolve`): --seed, --duration, --rate, --observers, --feedback, --realtime, --layout,
    --no-wind, --no-noise."""
    parser.add_argument('--seed', type=int)
    parser.add_argument('--duration', type=float, help='flight length (s)')
    parser.add_argument('--rate', type=float, help='step rate (Hz)')
    parser.add_argument('--observers', help='comma-separated observer names')
    parser.add_argument('--feedback', help='observer feeding the controller')
    parser.add_argument('--realtime', action='store_true', help='step on the wall clock')
    parser.add_argument('--layout', help='which nodes share a process: composed (one container '
                        'process), processes (one per node) or groups "plant,controller;smo;'
                        'recorder" (run.layout; docs/protocol.md "Process layout")')
    parser.add_argument('--no-wind', action='store_true')
    parser.add_argument('--no-noise', action='store_true')


def config_from_args(args, pin_weights: bool = True) -> dict:
    """The resolved configuration of the verb's options (those it has; others are absent)."""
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
    if getattr(args, 'layout', None):
        overrides['layout'] = args.layout
    return resolve(args.config, sets, pin_weights=pin_weights, **overrides)


def default_run_folder() -> Path:
    """runs/<timestamp>, the run folder of `quad fly` and `quad replay` without --out."""
    return Path('runs') / _dt.datetime.now().strftime('%Y%m%d-%H%M%S-%f')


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


def live_graph(run_dir) -> dict:
    """The graph.json of the live run (see live_run); RemoteError if it is no longer live."""
    from ..launch.session import RemoteError
    folder = live_run(run_dir)
    graph = json.loads((folder / 'graph.json').read_text())
    if not graph.get('live'):
        raise RemoteError(f'the run in {folder} is not live')
    return graph


def graph_with_node(run_dir, node: str, verb: str) -> tuple[dict | None, int]:
    """(the live graph.json, 0) when it has `node`, else (None, exit code) after saying why
    on stderr as `quad VERB: ...`: 1 no live run, 2 no such node."""
    from ..launch.session import RemoteError
    try:
        graph = live_graph(run_dir)
    except RemoteError as exc:
        print(f'quad {verb}: {exc}', file=sys.stderr)
        return None, 1
    if node not in graph.get('nodes', {}):
        print(f'quad {verb}: no node {node!r} in the run (nodes: '
              f'{", ".join(sorted(graph.get("nodes", {})))})', file=sys.stderr)
        return None, 2
    return graph, 0


def ask_graph(graph: dict, node_name: str, parameter: str, value: str, then=None):
    """Set a string parameter of a node of the live graph through its parameter service;
    RemoteError with the node's reason if refused. then(session): runs after an accepted
    request, in the same DDS session (e.g. to wait for what the graph reports)."""
    from ..launch.session import GraphSession, RemoteError
    with GraphSession(graph['domain_id'], graph.get('run_id', 'cli'), 'quad_cli') as session:
        result = session.set_parameter(node_name, parameter, value)
        if not result.successful:
            raise RemoteError(f'refused: {result.reason}')
        return then(session) if then is not None else None


def listen_events(session, node: str, kind: str) -> list[dict]:
    """The `kind` events (quad_msgs_py.diagnostics.parse_event's dicts) that `node` reports on
    /diagnostics from now on, appended as the session spins."""
    from diagnostic_msgs.msg import DiagnosticArray

    from quad_msgs_py import diagnostics as D
    from quad_msgs_py import topics as T
    from quad_msgs_py.qos import qos_for
    events: list = []

    def on_diagnostics(msg):
        for status in msg.status:
            event = D.parse_event(status)
            if event and event['node'] == node and event['kind'] == kind:
                events.append(event)

    session.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, on_diagnostics,
                                     qos_for(T.DIAGNOSTICS))
    return events
