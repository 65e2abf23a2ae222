"""`quad switch`: which observer feeds the running controller, from its next step
(docs/protocol.md "Command line")."""
from __future__ import annotations

import sys

from .common import ask_graph, live_graph


def add_parser(sub) -> None:
    switch = sub.add_parser('switch', help='change which observer feeds the running controller')
    switch.add_argument('name', metavar='NAME')
    switch.add_argument('--run', help='run folder (default: the newest live run under runs/)')
    switch.set_defaults(func=run)


def run(args) -> int:
    """Set the running controller's `feedback` parameter through its parameter service."""
    from ..launch.session import RemoteError
    try:
        ask_graph(live_graph(args.run), 'controller', 'feedback', args.name)
    except RemoteError as exc:
        print(f'quad switch: {exc}', file=sys.stderr)
        return 1
    print(f'quad switch: the controller takes {args.name} at its next step')
    return 0
