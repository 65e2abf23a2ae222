"""Starts a run's node graph, watches it, records it, stops it, scores it.

The nodes run in the processes `run.layout` names (quad_bringup.config.layout: one
container process for all, one process per node, or groups; a group of more than one node is
a container, quad_bringup.launch.container). Every process has its own process group
(`os.setsid`) and a parent-death signal so none outlives a SIGKILLed launcher. Shutdown:
processes without the recorder first, the recorder's last (a container stops its producers
before its recorder), each group SIGINT -> SIGTERM -> SIGKILL (each followed by SIGCONT, so
a stopped process gets it too).

Watchdogs (wall time): before step 0, `run.startup_timeout_s` (the plant aborts then);
after it, a run ends when neither the recorder's progress nor /diagnostics (the plant's
health, 1 Hz of sim time, and every node's events) has moved for `stall_limit_s` (a
SIGSTOPped plant), or when the recorder has not finished `recorder_grace_s` after the
plant's end report (a stopped or wedged recorder: it is stopped and its bag recovered).
"""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from ..config import to_parameter_file
from ..errors import RunFolderExists
from quad_msgs_py.parameters import node_parameter_file
from ..runinfo import run_metadata
from .processes import NodeProcess, cpu_seconds, spawn, stop
from .domain import DomainLease, apply_to_this_process, run_environment
from quad_msgs_py.graph import LAUNCHED_ENV, RECORDER, PLANT, active_observers, is_replay
from quad_msgs_py import topics as T

CPU_SAMPLE_S = 0.25


def recorder_grace_s(cfg: dict) -> float:
    """How long the recorder may take to finish after the plant's end report: it waits up
    to run.timeout_s for lagging topics, then writes the summary."""
    return 2.0 * float(cfg['run']['timeout_s']) + 5.0


def stall_limit_s(cfg: dict, n_nodes: int) -> float:
    """No step for this long after step 0 ends the run: the plant's own timeouts, one node
    after another, take at most timeout_s each, and a participant's first delivery (an
    observer joining in flight) may take run.startup_timeout_s."""
    run = cfg['run']
    return float(run['timeout_s']) * (n_nodes + 2) + float(run['startup_timeout_s']) + 10.0


@dataclass
class RunResult:
    out_dir: Path
    bag_dir: Path
    outcome: str
    reason: str
    end_info: dict
    wall_s: float
    sim_s: float
    domain_id: int
    exit_codes: dict = field(default_factory=dict)
    recovered: dict | None = None
    cpu_s: dict = field(default_factory=dict)      # node -> CPU seconds (user + system)

    @property
    def real_time_factor(self) -> float:
        return self.sim_s / self.wall_s if self.wall_s > 0 else float('nan')


class Progress:
    """One status line: sim time, real-time factor, ETA."""

    def __init__(self, total_s: float, enabled: bool):
        self.total_s = total_s
        self.enabled = enabled
        self.t0 = None
        self.last_print = 0.0

    def update(self, sim_s: float, final: bool = False):
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        if not self.enabled or (not final and now - self.last_print < 0.5):
            return
        self.last_print = now
        wall = now - self.t0
        rtf = sim_s / wall if wall > 0 else 0.0
        eta = (self.total_s - sim_s) / rtf if rtf > 0 else float('inf')
        line = (f'\r  sim {sim_s:7.2f} / {self.total_s:.0f} s   real-time factor {rtf:5.2f}'
                f'   ETA {eta:6.1f} s ')
        sys.stderr.write(line + ('\n' if final else ''))
        sys.stderr.flush()


def write_run_files(cfg: dict, out_dir: Path) -> tuple[Path, Path, Path]:
    """What every node of a run is started from (docs/protocol.md "Run folder"): config.json
    (the resolved configuration, every node's --config), config.yaml (the same as an overlay
    `quad fly --config` takes), params.yaml (as ROS 2 node parameters: --params-file) and
    run_metadata.json (the recorder's --metadata). Returns (config, params, metadata)."""
    out_dir = Path(out_dir)
    config_path = out_dir / 'config.json'
    config_path.write_text(json.dumps(cfg, indent=1, sort_keys=True))
    (out_dir / 'config.yaml').write_text(to_parameter_file(cfg))
    params_path = out_dir / 'params.yaml'
    params_path.write_text(node_parameter_file(cfg))
    metadata_path = out_dir / 'run_metadata.json'
    metadata_path.write_text(json.dumps(run_metadata(cfg), indent=1, sort_keys=True))
    return config_path, params_path, metadata_path


def process_commands(cfg: dict, config_path: Path, bag_dir: Path, metadata_path: Path,
                     params_path: Path | None = None,
                     foxglove: str | None = None) -> list[tuple[str, list[str], list]]:
    """(process name, its nodes, argv) for every process of run.layout, in start order: a
    lone node's own executable (node_commands), a group's container_node."""
    from ..config.layout import named_groups, run_nodes
    own = dict(node_commands(cfg, config_path, bag_dir, metadata_path, params_path, foxglove))
    out = []
    for name, nodes in named_groups(cfg['run']['layout'], run_nodes(cfg)):
        if len(nodes) == 1:
            out.append((name, nodes, own[nodes[0]]))
            continue
        argv = [sys.executable, '-m', 'quad_bringup.launch.container', '--config',
                str(config_path), '--nodes', ','.join(nodes)]
        if RECORDER in nodes:
            argv += ['--out', str(bag_dir), '--metadata', str(metadata_path),
                     '--exit-with', RECORDER] + (['--foxglove', foxglove] if foxglove else [])
        out.append((name, nodes, _with_parameters([(name, argv)], params_path)[0][1]))
    return out


def node_commands(cfg: dict, config_path: Path, bag_dir: Path, metadata_path: Path,
                  params_path: Path | None = None, foxglove: str | None = None) -> list:
    """(name, argv) for every node, in start order: recorder first, plant last.
    params_path: the run's ROS 2 parameter file (params.yaml), given to every node after
    `--ros-args --params-file`; foxglove: HOST:PORT of the recorder's live view (off: None)."""
    py = sys.executable
    recorder = [py, '-m', 'quad_bringup.record.recorder_node', '--config', str(config_path),
                '--out', str(bag_dir), '--metadata', str(metadata_path)]
    if foxglove:
        recorder += ['--foxglove', foxglove]
    cmds = [('recorder', recorder)]
    user_classes = cfg['run'].get('observer_classes', {}) or {}
    for name in active_observers(cfg):
        argv = [py, '-m', 'quad_observers.node', '--config', str(config_path), '--name', name]
        if name in user_classes:
            argv += ['--class', user_classes[name]]
        cmds.append((name, argv))
    if is_replay(cfg):          # the player stands in for the plant and the controller
        cmds.append(('plant', [py, '-m', 'quad_bringup.record.player_node', '--config',
                               str(config_path)]))
        return _with_parameters(cmds, params_path)
    cmds.append(('controller', [py, '-m', 'quad_smc.node', '--config', str(config_path)]))
    cmds.append(('plant', [py, '-m', 'quad_plant.node', '--config', str(config_path)]))
    return _with_parameters(cmds, params_path)


def _with_parameters(cmds: list, params_path: Path | None) -> list:
    if params_path is None:
        return cmds
    return [(name, argv + ['--ros-args', '--params-file', str(params_path)])
            for name, argv in cmds]


def launch(cfg: dict, out_dir, show_progress: bool = True, score: bool = True,
           foxglove: str | None = None) -> RunResult:
    """Fly one configuration as the node graph; leaves the run folder (docs/protocol.md "Run folder").
    foxglove: HOST:PORT for the recorder's Foxglove live view (docs/live-view.md); off when
    None. It is not part of the configuration: a viewer never changes the flight."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Int64, String

    from quad_msgs_py import sync
    from quad_msgs_py.convert import MessageError
    from quad_msgs_py.qos import qos_for

    from .live import LiveObservers

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if (out_dir / 'flight').exists():
        raise RunFolderExists(f'{out_dir}/flight exists already: choose a new --out')
    log_dir = out_dir / 'logs'
    log_dir.mkdir(exist_ok=True)
    config_path, params_path, metadata_path = write_run_files(cfg, out_dir)
    bag_dir = out_dir / 'flight'
    rate = float(cfg['run']['rate_hz'])
    duration = float(cfg['run']['duration_s'])
    timeout_s = float(cfg['run']['timeout_s'])

    run_id = uuid.uuid4().hex[:12]
    lease = DomainLease.acquire()
    env = run_environment(lease.domain_id, run_id)
    env['ROS_LOG_DIR'] = str(log_dir / 'ros')
    env[LAUNCHED_ENV] = '1'                 # the nodes count this launcher's monitor in
    apply_to_this_process(lease.domain_id, run_id)

    stop_requested = []
    # Ctrl-C / SIGTERM stop the flight cleanly; signals reach the main thread only.
    in_main = threading.current_thread() is threading.main_thread()
    previous = {s: signal.signal(s, lambda signum, frame: stop_requested.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)} if in_main else {}
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    monitor = rclpy.create_node('launcher', context=context)
    state = {'progress': -1, 'end': None, 'diagnostics': 0}
    monitor.create_subscription(Int64, T.SYNC_PROGRESS,
                                lambda m: state.__setitem__('progress', max(state['progress'], m.data)),
                                qos_for(T.SYNC_PROGRESS))

    def on_end(msg):
        try:
            state['end'] = sync.parse_end(msg.data)
        except MessageError as exc:
            monitor.get_logger().warning(f'ignored a bad end report: {exc}')

    def on_diagnostics(data):       # the plant is alive (raw: nothing to decode). Not /clock:
        state['diagnostics'] += 1   # 200 callbacks a sim second tripled the launcher's CPU

    monitor.create_subscription(String, T.SYNC_END, on_end, qos_for(T.SYNC_END))
    monitor.create_subscription(DiagnosticArray, T.DIAGNOSTICS, on_diagnostics,
                                qos_for(T.DIAGNOSTICS), raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(monitor)

    processes: list[NodeProcess] = []
    live = LiveObservers(
        monitor, cfg, out_dir, processes, lambda name, argv: spawn(name, argv, env, log_dir),
        lambda: write_graph_json(out_dir, run_id, lease.domain_id, processes, live=True))
    progress = Progress(duration, show_progress)
    started = time.monotonic()
    launcher_cpu0 = time.process_time()
    cpu: dict[str, float] = {}          # last CPU reading of each node while it lived
    first_progress_wall = None
    last_advance_wall = started
    last_cpu_sample = 0.0
    last_activity = None
    end_wall = None
    reason = ''
    try:
        for name, nodes, argv in process_commands(cfg, config_path, bag_dir, metadata_path,
                                                  params_path, foxglove):
            processes.append(spawn(name, argv, env, log_dir, nodes))
        write_graph_json(out_dir, run_id, lease.domain_id, processes, live=True)
        host = {node: p for p in processes for node in p.nodes}   # node -> its process
        # Hang watchdogs: the plant's own timeouts end a stuck flight long before.
        startup_limit = float(cfg['run']['startup_timeout_s']) + timeout_s + 10
        stall_limit = stall_limit_s(cfg, len(host))         # nodes, in any layout
        while True:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now - last_cpu_sample > CPU_SAMPLE_S:
                last_cpu_sample = now
                for p in processes:
                    reading = cpu_seconds(p.pid) if p.popen.returncode is None else None
                    if reading is not None:
                        cpu[p.name] = reading
            activity = (state['progress'], state['diagnostics'])
            if activity != last_activity:
                if first_progress_wall is None and state['progress'] >= 0:
                    first_progress_wall = now
                    live.flying = True
                    write_graph_json(out_dir, run_id, lease.domain_id, processes, live=True,
                                     topics=introspect(monitor, cfg))
                last_activity = activity
                last_advance_wall = now
                progress.update((max(state['progress'], 0) + 1) / rate)
            if state['end'] is not None and end_wall is None:
                end_wall = now
                live.flying = False
            if not host[RECORDER].alive():              # bag finished (or recorder died)
                code = host[RECORDER].popen.returncode
                if code != 0 and len(host[RECORDER].nodes) > 1:
                    reason = f'{host[RECORDER].name} exited with code {code}' + \
                        _process_of(host[RECORDER])
                break
            if stop_requested:
                reason = f'stopped by signal {signal.Signals(stop_requested[0]).name}'
                break
            if not host[PLANT].alive() and state['end'] is None:
                reason = (f'plant exited with code {host[PLANT].popen.returncode}'
                          + _process_of(host[PLANT]))
                break
            if end_wall is not None and now - end_wall > recorder_grace_s(cfg):
                reason = (f'the recorder had not finished {recorder_grace_s(cfg):.0f} s after '
                          'the end of the flight; stopped' + blocked_callbacks(processes))
                break
            limit = startup_limit if first_progress_wall is None else stall_limit
            if end_wall is None and now - last_advance_wall > limit:
                reason = (f'no step for {limit:.0f} s (hang watchdog)'
                          + blocked_callbacks(processes))
                break
        finished_wall = time.monotonic()
        cpu['launcher'] = time.process_time() - launcher_cpu0
        progress.update((max(state['progress'], 0) + 1) / rate, final=True)
    finally:
        live.flying = False
        recorder = [p for p in processes if RECORDER in p.nodes]
        stop([p for p in processes if p not in recorder])
        stop(recorder)
        write_graph_json(out_dir, run_id, lease.domain_id, processes, live=False)
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)
        for s, handler in previous.items():
            signal.signal(s, handler)
        lease.release()

    exit_codes = {p.name: p.popen.returncode for p in processes}
    recovered = None
    if host[RECORDER].popen.returncode != 0:
        recovered = recover_bag(bag_dir)
    end = state['end'] or {}
    outcome = end.get('outcome', 'aborted')
    if not end:
        reason = reason or 'the flight did not end normally'
    else:
        reason = reason or end.get('reason', '')
    wall = finished_wall - (first_progress_wall or started)
    # Sim time flown: the plant's end report (a stopped recorder's progress lags it), else
    # the recorder's progress
    sim = ((end['last_step'] + 1) if end else max(state['progress'] + 1, 0)) / rate
    result = RunResult(out_dir=out_dir, bag_dir=bag_dir, outcome=outcome, reason=reason,
                       end_info=end, wall_s=wall, sim_s=sim, domain_id=lease.domain_id,
                       exit_codes=exit_codes, recovered=recovered,
                       cpu_s=cpu)
    if score:
        from ..evaluate.score import write_run_scores
        write_run_scores(out_dir, bag_dir)
    return result


def recover_bag(bag_dir: Path) -> dict | None:
    """The recorder died: turn every complete chunk into a finished bag, keep the raw file."""
    from ..record.bag import recover
    raws = sorted(bag_dir.glob('*.mcap')) if bag_dir.exists() else []
    if not raws:
        return None
    raw_dir = bag_dir.with_name(bag_dir.name + '.raw')
    bag_dir.rename(raw_dir)
    return recover(raw_dir / raws[0].name, bag_dir)


def introspect(node, cfg: dict) -> dict:
    """Who publishes and subscribes each graph topic, as DDS discovery sees it."""
    topics = {}
    for topic, _ in T.recorded_topics(active_observers(cfg)):
        topics[topic] = {
            'publishers': sorted(i.node_name for i in node.get_publishers_info_by_topic(topic)),
            'subscribers': sorted(i.node_name for i in node.get_subscriptions_info_by_topic(topic)),
        }
    return topics


def _process_of(process) -> str:
    """' (process NAME: NODES)' for a container, else ''."""
    if len(process.nodes) == 1:
        return ''
    return f' (process {process.name}: {", ".join(process.nodes)})'


def blocked_callbacks(processes) -> str:
    """'; NODE's callback CALLBACK holds process P (for S s so far)' for each container whose
    log says a callback is holding its thread (quad_msgs_py.callbacks), else ''."""
    from quad_msgs_py.callbacks import last_blocked
    found = []
    for p in processes:
        if len(p.nodes) < 2 or not p.alive():
            continue
        try:
            record = last_blocked(p.log_path.read_text(errors='replace'))
        except OSError:
            continue
        if record is not None:
            found.append(f"; {record.get('node')}'s callback {record.get('callback')} holds "
                         f"process {p.name} ({', '.join(p.nodes)}): {record.get('held_s')} s "
                         'when last reported')
    return ''.join(found)


def write_graph_json(out_dir: Path, run_id: str, domain_id: int, processes, live: bool,
                     topics: dict | None = None):
    """graph.json: the run's domain, every node (its process's pid, argv and log, and the
    process's name) and every process (its nodes), the topics as discovery saw them."""
    path = out_dir / 'graph.json'
    previous = json.loads(path.read_text()) if path.exists() else {}
    nodes, by_process = {}, {}
    for p in processes:
        by_process[p.name] = {'pid': p.pid, 'nodes': list(p.nodes), 'argv': p.argv,
                              'log': str(p.log_path)}
        for node in p.nodes:
            nodes[node] = {'pid': p.pid, 'argv': p.argv, 'log': str(p.log_path),
                           'process': p.name}
    graph = {'run_id': run_id, 'domain_id': domain_id, 'launcher_pid': os.getpid(),
             'live': live, 'nodes': nodes, 'processes': by_process,
             'topics': topics if topics is not None else previous.get('topics', {})}
    tmp = out_dir / 'graph.json.tmp'
    tmp.write_text(json.dumps(graph, indent=1))
    tmp.replace(out_dir / 'graph.json')
