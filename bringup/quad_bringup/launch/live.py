"""`quad observer start|stop`: the launcher's side of adding and removing observers in flight.

The CLI sets the launcher node's parameter `observer_request` (JSON: {"action": "start" |
"stop", "name": NAME, "class": MODULE:CLASS or "", "set": [NAME.KEY=VALUE, ...], "request":
ID}) through its parameter
service. The request is checked at once (a valid, unused name; a class that builds from the
run's configuration; not the observer feeding the controller; the flight under way) and
refused with the reason, which the CLI prints. Accepted:
- start: the launcher announces `add` on /quad/sync/membership (plant, controller and
  recorder subscribe to the new estimate topic), then spawns the observer node with
  `--join`, as its own child; the plant names the join step k0 on /quad/sync/joined.
- stop: it announces `remove`; the plant stops waiting for the observer and says after which
  step (`left`); the observer node exits by itself, and the launcher stops it if it lingers.
"""
from __future__ import annotations

import copy
import json
import sys
import threading
from pathlib import Path

from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import String

from quad_msgs_py import sync as M
from quad_msgs_py import topics as T
from quad_msgs_py.convert import MessageError
from quad_msgs_py.graph import active_observers, is_replay
from quad_msgs_py.qos import qos_for

REQUEST_PARAMETER = 'observer_request'
START, STOP = 'start', 'stop'


class RequestRefused(ValueError):
    pass


class LiveObservers:
    def __init__(self, monitor, cfg: dict, out_dir: Path, processes: list, spawn, on_spawned):
        """processes: the launcher's NodeProcess list (started observers are appended);
        spawn(name, argv) -> NodeProcess; on_spawned(): the process list changed."""
        self.cfg = cfg
        self.out_dir = out_dir
        self.processes = processes
        self.spawn = spawn
        self.on_spawned = on_spawned
        self.flying = False                 # the launcher sets it at the first step
        self.members = set(active_observers(cfg))
        self.feedback = cfg['controller']['feedback']
        self.history: list[dict] = []              # joined / left reports, for the run
        self.pub_membership = monitor.create_publisher(String, T.SYNC_MEMBERSHIP,
                                                       qos_for(T.SYNC_MEMBERSHIP))
        monitor.create_subscription(String, T.SYNC_JOINED, self.on_joined,
                                    qos_for(T.SYNC_JOINED))
        monitor.create_subscription(String, T.FEEDBACK, self.on_feedback, qos_for(T.FEEDBACK))
        monitor.declare_parameter(REQUEST_PARAMETER, '')
        monitor.add_on_set_parameters_callback(self.on_set_parameters)

    # -- the parameter service ----------------------------------------------------------
    def on_set_parameters(self, params):
        for param in params:
            if param.name != REQUEST_PARAMETER:
                continue
            try:
                self.handle(param.value)
            except RequestRefused as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def handle(self, text):
        try:
            request = json.loads(text)
            action, name = request['action'], request['name']
        except (TypeError, ValueError, KeyError):
            raise RequestRefused(f'malformed request {str(text)[:200]!r}: expected JSON with '
                                 'action and name') from None
        if action not in (START, STOP):
            raise RequestRefused(f'unknown action {action!r}: start or stop')
        try:
            T.validate_observer_name(name)
        except ValueError as exc:
            raise RequestRefused(str(exc)) from None
        if not self.flying:
            raise RequestRefused('the flight is not under way (it has not reached step 0, or '
                                 'it has ended)')
        if is_replay(self.cfg):
            raise RequestRefused('observers cannot be started or stopped in a replay')
        request_id = str(request.get('request', ''))
        if action == START:
            settings = request.get('set') or []
            if not isinstance(settings, list) or not all(isinstance(a, str) for a in settings):
                raise RequestRefused(f'"set" must be a list of NAME.KEY=VALUE, got {settings!r}')
            self.start(name, str(request.get('class') or ''), settings, request_id)
        else:
            self.stop(name, request_id)

    def start(self, name: str, class_spec: str, settings: list, request_id: str):
        from ..config import ConfigError, check_observer, record_weights, set_observer_keys
        if name in self.members:
            raise RequestRefused(f'{name} is already in the graph (observers now: '
                                 f'{sorted(self.members)})')
        cfg = copy.deepcopy(self.cfg)
        try:
            set_observer_keys(cfg, name, settings)
            record_weights(cfg, [name])
            check_observer(cfg, name, class_spec or name)
        except ConfigError as exc:
            raise RequestRefused(str(exc)) from None
        config_path = self.out_dir / f'config.{name}.json'
        config_path.write_text(json.dumps(cfg, indent=1, sort_keys=True))
        argv = [sys.executable, '-m', 'quad_observers.node', '--config', str(config_path),
                '--name', name, '--join']
        if class_spec:
            argv += ['--class', class_spec]
        # Subscribers first: the node's handshake then proves the graph hears its topic.
        self.pub_membership.publish(M.encode(M.ADD, name, request_id))
        self.members.add(name)
        self.processes.append(self.spawn(name, argv))
        self.on_spawned()

    def stop(self, name: str, request_id: str):
        if name not in self.members:
            raise RequestRefused(f'{name} is not in the graph (observers now: '
                                 f'{sorted(self.members)})')
        if name == self.feedback:
            raise RequestRefused(f'{name} feeds the controller: `quad switch` to another '
                                 'observer first')
        self.pub_membership.publish(M.encode(M.REMOVE, name, request_id))

    # -- what the graph says -------------------------------------------------------------
    def on_feedback(self, msg):
        self.feedback = msg.data

    def on_joined(self, msg):
        try:
            change = M.decode(msg, (M.JOINED, M.LEFT))
        except MessageError:
            return
        self.history.append(change)
        if change['action'] == M.LEFT:
            self.members.discard(change['name'])
            from .processes import stop          # it exits by itself; make sure of it
            mine = [p for p in self.processes if p.nodes == (change['name'],) and p.alive()]
            threading.Thread(target=stop, args=(mine,), daemon=True).start()
