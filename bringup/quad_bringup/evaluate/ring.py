"""The bare lockstep ring: the floor of the graph's cost per step (`quad bench`, issue 12).

The same nodes as the node graph (plant, controller, each observer, recorder), each an
rclpy node on the EventsExecutor (quad_bringup.evaluate.ring_node), that per step does
exactly the graph's publishes and takes (the same topic names and counts per step, the
graph's QoS: quad_msgs_py.qos.qos_for, STEP_QOS for every per-step topic) with
empty payloads, in the graph's order (docs/protocol.md "One step k"): the plant publishes
its per-step topics, each observer takes what it subscribes (y and u; the oracle the truth)
and publishes its estimate, the controller takes every estimate and publishes on the
feedback observer's, the recorder takes every recorded per-step topic and publishes its
progress every PROGRESS_EVERY_STEPS steps, the plant takes rotor_cmd, every estimate and
the progress (within run.recorder_window_steps) and steps. What each node publishes and
takes is derived from quad_msgs_py.graph.graph_plan, never listed by hand.

Not in the ring (none of it is per-step traffic): /diagnostics (1 Hz health and events),
/quad/feedback (once, and on a switch), the /quad/sync/ ready, end, membership and joined
topics, and the launcher's monitor (which also takes the recorder's progress: 1 take per
PROGRESS_EVERY_STEPS steps more in the graph). The ring's steps per second is the most a
lockstep graph of these nodes in that process layout can reach on this machine: the
middleware and executor floor, with no numerics, conversions or bag.

The layout says which nodes share a process, in the graph's `run.layout` syntax and with
its parser and process names (quad_bringup.config.layout): 'processes' (one process per
node), 'composed' (every node in one process, on one EventsExecutor, one context), or groups
'plant,controller;mlnn,smo;recorder' (a node not named gets a process of its own). Nodes
sharing a process share its CPU: the CPU per step is reported per process
(RingResult.cpu_ms_per_step_by_process; RingResult.processes says which nodes each has).
"""
from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

from quad_msgs_py import topics as T
from quad_msgs_py.graph import LAUNCHER, PLANT, CONTROLLER, RECORDER, graph_plan

from ..config.layout import named_groups, start_order
from ..launch.domain import DomainLease, run_environment

#: The recorder publishes its progress every this many steps (the recorder node's rule).
try:
    from ..record.recorder_node import PROGRESS_EVERY_STEPS
except ImportError:          # (rclpy missing: only the count table is wanted)
    PROGRESS_EVERY_STEPS = 10

#: The order of a node's publishes within a step, as the nodes publish: the plant its
#: measurement first (critical path), then truth, wind, rotor speeds, clock; the controller
#: rotor_cmd, control, reference; an observer its estimate; the recorder its progress.
PUBLISH_ORDER = (T.MEASUREMENT, T.TRUTH, T.WIND, T.ROTOR_SPEEDS, T.CLOCK, T.ROTOR_CMD,
                 T.CONTROL, T.REFERENCE)


def _order(topic: str):
    if topic in PUBLISH_ORDER:
        return (0, PUBLISH_ORDER.index(topic), topic)
    return (1 if T.observer_from_topic(topic) else 2, 0, topic)


def ring_topics(observers) -> set[str]:
    """The topics with per-step traffic: every per-step recorded topic and the progress."""
    return {t for t, _ in T.per_step_topics(observers)} | {T.SYNC_PROGRESS}


def ring_plan(observers, feedback: str) -> dict[str, dict[str, list[str]]]:
    """{node: {'pub': topics, 'sub': topics}}: graph_plan's nodes (not the launcher's
    monitor) restricted to the per-step topics; publishes in the nodes' order."""
    plan = graph_plan(list(observers), feedback)
    keep = ring_topics(observers)
    return {name: {'pub': sorted(io['pub'] & keep, key=_order),
                   'sub': sorted(io['sub'] & keep, key=_order)}
            for name, io in plan.items() if name != LAUNCHER}


def role_of(name: str) -> str:
    return name if name in (PLANT, CONTROLLER, RECORDER) else 'observer'


def per_step(topic: str) -> float:
    """Messages per step on a ring topic."""
    return 1.0 / PROGRESS_EVERY_STEPS if topic == T.SYNC_PROGRESS else 1.0


def count_table(observers, feedback: str) -> dict[str, dict[str, float]]:
    """Expected publishes and takes per step of each node (from the graph plan)."""
    plan = ring_plan(observers, feedback)
    table = {name: {'publishes': sum(per_step(t) for t in io['pub']),
                    'takes': sum(per_step(t) for t in io['sub'])} for name, io in plan.items()}
    table['total'] = {key: sum(row[key] for row in table.values())
                      for key in ('publishes', 'takes')}
    return table


def mixed_layout(observers) -> str:
    """The mixed layout of the bench: plant, controller and recorder in one process, the
    observers in a second."""
    return f'{PLANT},{CONTROLLER},{RECORDER};' + ','.join(observers)


@dataclass
class RingResult:
    observers: list
    n_steps: int
    timed_steps: int
    wall_s: float                      # the plant's wall time over the timed steps
    rate_hz: float
    nodes: dict = field(default_factory=dict)     # name -> the node's RESULT
    startup_s: float = 0.0                        # spawn to every node READY
    layout: str = 'processes'
    processes: dict = field(default_factory=dict)   # process name -> [node names]
    process_results: dict = field(default_factory=dict)   # process name -> its PROCESS

    @property
    def steps_per_s(self) -> float:
        return self.timed_steps / self.wall_s

    @property
    def real_time_factor(self) -> float:
        return self.steps_per_s / self.rate_hz

    def counts(self) -> dict[str, dict[str, float]]:
        """Measured publishes and takes per step of each node, and the total."""
        table = {name: {'publishes': sum(r['published'].values()) / r['steps'],
                        'takes': sum(r['takes'].values()) / r['steps']}
                 for name, r in self.nodes.items()}
        table['total'] = {key: sum(row[key] for row in table.values())
                          for key in ('publishes', 'takes')}
        return table

    def cpu_ms_per_step(self) -> dict[str, float]:
        """Per node: the CPU ms per step of the node's process over the node's timed steps
        (a node sharing a process is charged the whole process's: see the by-process)."""
        return {name: r['cpu_s'] / max(r['timed_steps'], 1) * 1e3
                for name, r in self.nodes.items()}

    def cpu_ms_per_step_by_process(self) -> dict[str, float]:
        """CPU ms per step of each process (all its nodes), over its timed steps (from the
        first of its nodes to reach the warm-up step to the last to do its last step)."""
        return {name: r['cpu_s'] / max(r['timed_steps'], 1) * 1e3
                for name, r in sorted(self.process_results.items(),
                                      key=lambda kv: list(self.processes).index(kv[0]))}

    def cpu_ms_per_step_total(self) -> float:
        """CPU ms per step of the whole ring (every process)."""
        return sum(self.cpu_ms_per_step_by_process().values())


def _reader(stream, q: queue.Queue, name: str):
    for line in stream:
        q.put((name, line.rstrip('\n')))
    q.put((name, None))


def run_ring(observers, feedback: str | None = None, n_steps: int = 2000,
             warmup: int = 200, window: int = 100, rate_hz: float = 200.0,
             timeout_s: float = 120.0, layout: str = 'processes') -> RingResult:
    """Fly the bare ring for n_steps (the first `warmup` steps untimed); its own domain id
    (DomainLease), loopback discovery, its nodes in processes as `layout` says
    ('processes', 'composed' or groups: quad_bringup.config.layout; ValueError for a bad
    one, before any process starts). RuntimeError on a stall."""
    observers = list(observers)
    feedback = feedback or observers[0]
    if n_steps < warmup + 2:
        raise ValueError(f'n_steps ({n_steps}) must exceed warmup ({warmup}) + 1')
    plan = ring_plan(observers, feedback)
    # the launcher's start order: the same process names
    processes = dict(named_groups(layout, start_order(observers)))
    where = {node: pname for pname, group in processes.items() for node in group}
    lease = DomainLease.acquire()
    env = run_environment(lease.domain_id, f'ring-{os.getpid()}')
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    q: queue.Queue = queue.Queue()
    try:
        started = time.monotonic()
        for pname, group in processes.items():
            specs = []
            for name in group:
                io = plan[name]
                need = {t: sum(1 for other, oio in plan.items()
                               if other != name and t in oio['sub']) for t in io['pub']}
                specs.append({'name': name, 'role': role_of(name), 'pub': io['pub'],
                              'sub': io['sub'], 'need': need, 'n_steps': n_steps,
                              'warmup': warmup, 'window': window,
                              'progress_every': PROGRESS_EVERY_STEPS, 'feedback': feedback})
            logs[pname] = tempfile.TemporaryFile(mode='w+')
            procs[pname] = p = subprocess.Popen(
                [sys.executable, '-m', 'quad_bringup.evaluate.ring_node', json.dumps(specs)],
                env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=logs[pname],
                text=True, start_new_session=True)
            threading.Thread(target=_reader, args=(p.stdout, q, pname), daemon=True).start()
        ready, results, finals, ended, totals = set(), {}, {}, set(), {}

        def wait_for(pred, what: str, limit: float):
            deadline = time.monotonic() + limit
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise RuntimeError(f'ring: {what} not within {limit:.0f} s '
                                       f'(ready {sorted(ready)}, done {sorted(results)})')
                try:
                    pname, line = q.get(timeout=min(left, 0.5))
                except queue.Empty:
                    continue
                if line is None:
                    ended.add(pname)
                    if not set(processes[pname]) <= set(results) or pname not in totals:
                        logs[pname].seek(0)
                        raise RuntimeError(f'ring: {pname} exited (code {procs[pname].wait()}) '
                                           f'before its last step: {logs[pname].read()[-2000:]}')
                    continue
                kind, _, rest = line.partition(' ')
                if kind == 'PROCESS':
                    totals[pname] = json.loads(rest)
                    continue
                name, _, payload = rest.partition(' ')
                if kind not in ('READY', 'RESULT', 'FINAL') or name not in processes[pname]:
                    continue                # (not the protocol: a stray print)
                if kind == 'READY':
                    ready.add(name)
                elif kind == 'RESULT':
                    results[name] = json.loads(payload)
                else:
                    finals[name] = json.loads(payload)

        wait_for(lambda: ready == set(plan), 'every node ready', 60.0)
        startup = time.monotonic() - started
        go = procs[where[PLANT]]
        go.stdin.write('GO\n')
        go.stdin.flush()
        wait_for(lambda: set(results) == set(plan) and set(totals) == set(processes),
                 'the last step', timeout_s)
        for p in procs.values():
            p.stdin.close()                 # the nodes report FINAL and exit
        # the FINAL lines, not the exits: a process may take its time in rclpy's shutdown
        # (seen once: 30 s were not enough); the block below stops it anyway
        wait_for(lambda: set(finals) | {n for pn in ended for n in processes[pn]} == set(plan),
                 'the final counts', 60.0)
        if set(finals) != set(plan):
            raise RuntimeError(f'ring: {sorted(set(plan) - set(finals))} exited without '
                               'their final counts')
    finally:
        for p in procs.values():
            try:
                p.stdin.close()
            except OSError:
                pass
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
        lease.release()
    for name, final in finals.items():        # counts at exit (timing: at the last step)
        results[name].update(final)
    plant = results[PLANT]
    return RingResult(observers=observers, n_steps=n_steps, timed_steps=plant['timed_steps'],
                      wall_s=plant['wall_s'], rate_hz=rate_hz, nodes=results,
                      startup_s=startup, layout=layout, processes=processes,
                      process_results=totals)


def format_counts(observers, feedback: str, result: RingResult | None = None) -> str:
    """The count table: publishes and takes per step of each node (plan; measured)."""
    expected = count_table(observers, feedback)
    measured = result.counts() if result is not None else None
    plan = ring_plan(observers, feedback)
    lines = [f'  {"node":<12} {"publishes/step":>15} {"takes/step":>11}'
             + ('  measured pub/take' if measured else '') + '  topics published | taken']
    for name in list(plan) + ['total']:
        e = expected[name]
        line = f'  {name:<12} {e["publishes"]:>15.2f} {e["takes"]:>11.2f}'
        if measured:
            m = measured.get(name)
            line += f'  {m["publishes"]:>8.2f}/{m["takes"]:<8.2f}' if m else f'  {"-":>17}'
        if name in plan:
            line += ('  ' + ', '.join(plan[name]['pub']) + ' | ' + ', '.join(plan[name]['sub']))
        lines.append(line)
    return '\n'.join(lines)


def _members(result: RingResult, process: str) -> str:
    nodes = result.processes[process]
    return '' if nodes == [process] else f' ({",".join(nodes)})'


def main(argv=None) -> int:
    """python -m quad_bringup.evaluate.ring [--steps N] [--observers a,b] [--layout L]"""
    import argparse
    parser = argparse.ArgumentParser(description='the bare lockstep ring (quad bench floor)')
    parser.add_argument('--steps', type=int, default=4000)
    parser.add_argument('--observers', default=None, help='one configuration, e.g. smo')
    parser.add_argument('--layout', default='processes',
                        help="which nodes share a process: processes (one each), composed "
                             "(all in one), mixed (plant,controller,recorder; the observers) "
                             "or groups, e.g. 'plant,controller;smo;recorder'")
    args = parser.parse_args(argv)
    configs = ([args.observers.split(',')] if args.observers else
               [['smo'], ['mlnn', 'shlnn', 'ekf', 'smo']])
    for observers in configs:
        layout = mixed_layout(observers) if args.layout == 'mixed' else args.layout
        try:
            result = run_ring(observers, n_steps=args.steps, warmup=min(200, args.steps // 5),
                              layout=layout)
        except ValueError as e:
            parser.error(str(e))
        print(f'ring {",".join(observers)}, layout {layout}: {result.steps_per_s:.0f} steps/s '
              f'= real-time factor {result.real_time_factor:.2f} at 200 Hz '
              f'({result.timed_steps} steps in {result.wall_s:.2f} s; start-up '
              f'{result.startup_s:.1f} s)')
        print(format_counts(observers, observers[0], result))
        print(f'  CPU ms per step: total {result.cpu_ms_per_step_total():.3f}; by process: '
              + ', '.join(f'{n}{_members(result, n)} {v:.3f}' for n, v in
                          result.cpu_ms_per_step_by_process().items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
