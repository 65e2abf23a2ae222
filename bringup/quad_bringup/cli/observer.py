"""`quad observer start|stop`: an observer (built-in or MODULE:CLASS) joins or leaves a
running flight (docs/protocol.md "Command line")."""
from __future__ import annotations

import json
import sys
import uuid

from .common import ask_graph, live_graph


def add_parser(sub) -> None:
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
    observer.set_defaults(func=run)


def run(args) -> int:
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
        report = ask_graph(live_graph(args.run), 'launcher', REQUEST_PARAMETER,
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
