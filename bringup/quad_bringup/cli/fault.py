"""`quad fault NODE KIND [--for S]`: inject a fault into a running node (docs/protocol.md
"Injected faults"): KIND silent, nan, stall (its callback blocks --for S seconds, default 1),
freeze, or clear (ends a silent, nan or freeze fault). It sets the node's `fault` parameter;
the node begins the fault at its next step and reports it as a `fault` event at that step,
whose step this prints. In any layout: the node is addressed by name, whichever process
hosts it. Exit codes: 0 injected, 1 refused (or the graph did not answer), 2 a malformed
request.
"""
from __future__ import annotations

import sys

from .common import graph_with_node, listen_events

REPORT_TIMEOUT_S = 5.0


def add_parser(sub) -> None:
    cmd = sub.add_parser('fault', help='inject a fault into a running node (silent, nan, '
                                       'stall, freeze, clear)')
    cmd.add_argument('node', help='the node: an observer, controller, plant, recorder')
    cmd.add_argument('kind', help='silent | nan | stall | freeze | clear')
    cmd.add_argument('--for', dest='for_s', type=float, metavar='S',
                     help='stall only: how long its callback blocks (s; default 1)')
    cmd.add_argument('--run', help='run folder (default: the newest live run under runs/)')
    cmd.set_defaults(func=run)


def request_text(kind: str, for_s: float | None) -> str:
    """The `fault` parameter's value: KIND or stall:SECONDS."""
    return kind if for_s is None else f'{kind}:{for_s:g}'


def run(args) -> int:
    from quad_msgs_py import faults as F

    from ..launch.session import GraphSession, RemoteError
    text = request_text(args.kind, args.for_s)
    try:
        F.parse_request(args.node, text)
    except F.FaultError as exc:
        print(f'quad fault: {exc}', file=sys.stderr)
        return 2
    graph, code = graph_with_node(args.run, args.node, 'fault')
    if graph is None:
        return code
    try:
        with GraphSession(graph['domain_id'], graph.get('run_id', 'cli'), 'quad_fault') as session:
            session.parameter_client(args.node)          # discovered early (session.py)
            reports = listen_events(session, args.node, 'fault')
            result = session.set_parameter(args.node, F.PARAMETER, text)
            if not result.successful:
                print(f'quad fault: refused: {result.reason}', file=sys.stderr)
                return 1
            session.spin_until(lambda: bool(reports), REPORT_TIMEOUT_S)
    except RemoteError as exc:
        print(f'quad fault: {exc}', file=sys.stderr)
        return 1
    when = (f"{reports[0]['detail']} (t = {reports[0]['t']:.3f} s)" if reports else
            'requested (it begins at the node\'s next step; no report seen yet)')
    print(f'quad fault: {args.node}: {when}')
    return 0

