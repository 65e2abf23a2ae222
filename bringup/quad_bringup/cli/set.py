"""`quad set NAME.KEY=VALUE`: change a running node's parameter (docs/configuration.md "ROS
parameters"): NAME is the node (an observer, `controller`, `plant`, `recorder`), KEY its
parameter (`k2`, `observer_poles`, `reference.x_m`, `run.case`). VALUE is YAML (0.7,
[1, 2, 3], true) converted to the parameter's declared type, since ROS 2 parameter types are
strict (an integer for a double parameter is refused by rclpy). The node takes the change at
its next step and reports it as a `param` event, whose step this prints; a read-only
parameter or a value the core refuses is refused with the reason and changes nothing.
Exit codes: 0 changed, 1 refused (or the graph did not answer), 2 a malformed request.
"""
from __future__ import annotations

import difflib
import sys

from .common import graph_with_node, listen_events

REPORT_TIMEOUT_S = 5.0


def add_parser(sub) -> None:
    cmd = sub.add_parser('set', help="change a running node's parameter (live gains)")
    cmd.add_argument('assignment', metavar='NAME.KEY=VALUE',
                     help='e.g. smo.k2=[0.5,0.5,0.5,1,1,1] or controller.kp=[...]')
    cmd.add_argument('--run', help='run folder (default: the newest live run under runs/)')
    cmd.set_defaults(func=run)


def parse_assignment(text: str) -> tuple[str, str, str]:
    """(node, parameter, value text) of NAME.KEY=VALUE; ValueError if malformed."""
    target, equals, value = text.partition('=')
    node, dot, key = target.strip().partition('.')
    if not equals or not dot or not node or not key:
        raise ValueError(f'expected NAME.KEY=VALUE (e.g. smo.k2=[0.5,0.5,0.5,1,1,1]), got '
                         f'{text!r}')
    return node, key, value.strip()


def run(args) -> int:
    from quad_msgs_py.parameters import convert_text

    from ..launch.session import GraphSession, RemoteError, parameter_kind_of_type
    try:
        node, key, text = parse_assignment(args.assignment)
    except ValueError as exc:
        print(f'quad set: {exc}', file=sys.stderr)
        return 2
    graph, code = graph_with_node(args.run, node, 'set')
    if graph is None:
        return code
    try:
        with GraphSession(graph['domain_id'], graph.get('run_id', 'cli'), 'quad_set') as session:
            session.parameter_client(node)              # discovered early (session.py)
            reports = listen_events(session, node, 'param')
            descriptor = session.describe_parameter(node, key)
            kind = parameter_kind_of_type(descriptor.type)
            if kind is None:
                names = session.list_parameters(node)
                close = difflib.get_close_matches(key, names, n=3)
                print(f'quad set: {node} has no parameter {key!r}'
                      + (f' (did you mean {", ".join(close)}?)' if close else ''),
                      file=sys.stderr)
                return 2
            if descriptor.read_only:
                print(f'quad set: refused: {descriptor.description or key + " is read-only"}',
                      file=sys.stderr)
                return 1
            try:
                value = convert_text(text, kind, f'{node}.{key}')
            except ValueError as exc:
                print(f'quad set: {exc}', file=sys.stderr)
                return 2
            result = session.set_parameter(node, key, value, kind=kind)
            if not result.successful:
                print(f'quad set: refused: {result.reason}', file=sys.stderr)
                return 1
            session.spin_until(lambda: bool(_param_steps(reports)), REPORT_TIMEOUT_S)
    except RemoteError as exc:
        print(f'quad set: {exc}', file=sys.stderr)
        return 1
    steps = _param_steps(reports)
    when = (f'from step {steps[0][0]} (t = {steps[0][1]:.3f} s)' if steps else
            'from its next step')
    print(f'quad set: {node}.{key} = {value!r} {when}')
    return 0


def _param_steps(events: list) -> list:
    """(step, t) of the `param` events heard (listen_events)."""
    from quad_msgs_py.parameters import parse_param_detail
    out = []
    for event in events:
        try:
            out.append((parse_param_detail(event['detail'])[0], event['t']))
        except ValueError:
            pass
    return out
