"""What several verbs of `quad` share: the configuration options and the configuration they
resolve to (through quad_bringup.config.options, as the Python API's), the exit codes of a
flight's outcome, and the live run a runtime change is sent to (docs/protocol.md "Command
line")."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..config import ConfigError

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


#: The configuration options (quad_bringup.config.options.CONFIG_OPTIONS), by the argparse
#: dest of the command-line option that gives each (the API's keywords are their names).
_CONFIG_DESTS = ('case', 'seed', 'duration', 'rate', 'observers', 'feedback', 'config', 'set',
                 'realtime', 'layout', 'no_wind', 'no_noise')


def options_from_args(args) -> dict:
    """The configuration options (quad_bringup.api.configure's keywords) of the verb's
    parsed options: those it has and that are given."""
    options = {}
    for dest in _CONFIG_DESTS:
        value = getattr(args, dest, None)
        if value is None or value is False or (isinstance(value, (str, list)) and not value):
            continue                            # not given (0 is a seed)
        options[dest] = value
    return options


def config_from_args(args, pin_weights: bool = True) -> dict:
    """The resolved configuration of the verb's options (quad_bringup.api.configure; with
    pin_weights=False for `quad train`)."""
    from ..config.options import configure_with
    return configure_with(options_from_args(args), pin_weights=pin_weights)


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
