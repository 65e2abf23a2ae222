"""The bare lockstep ring: the floor of the graph's cost per step (`quad bench`, issue 12).

The same processes as the node graph (plant, controller, each observer, recorder), each an
rclpy node on the EventsExecutor in its own process (quad_bringup.evaluate.ring_node), that
per step does exactly the graph's publishes and takes (the same topic names and counts per
step, the graph's QoS: quad_msgs_py.qos.qos_for, STEP_QOS for every per-step topic) with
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
lockstep graph of these processes can reach on this machine: the middleware and
executor floor, with no numerics, conversions or bag.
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


@dataclass
class RingResult:
    observers: list
    n_steps: int
    timed_steps: int
    wall_s: float                      # the plant's wall time over the timed steps
    rate_hz: float
    nodes: dict = field(default_factory=dict)     # name -> the node's RESULT
    startup_s: float = 0.0                        # spawn to every node READY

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
        return {name: r['cpu_s'] / max(r['timed_steps'], 1) * 1e3
                for name, r in self.nodes.items()}


def _reader(stream, q: queue.Queue, name: str):
    for line in stream:
        q.put((name, line.rstrip('\n')))
    q.put((name, None))


def run_ring(observers, feedback: str | None = None, n_steps: int = 2000,
             warmup: int = 200, window: int = 100, rate_hz: float = 200.0,
             timeout_s: float = 120.0) -> RingResult:
    """Fly the bare ring for n_steps (the first `warmup` steps untimed); its own domain id
    (DomainLease), loopback discovery, one process per node. RuntimeError on a stall."""
    observers = list(observers)
    feedback = feedback or observers[0]
    if n_steps < warmup + 2:
        raise ValueError(f'n_steps ({n_steps}) must exceed warmup ({warmup}) + 1')
    plan = ring_plan(observers, feedback)
    lease = DomainLease.acquire()
    env = run_environment(lease.domain_id, f'ring-{os.getpid()}')
    procs: dict[str, subprocess.Popen] = {}
    logs = {}
    q: queue.Queue = queue.Queue()
    try:
        started = time.monotonic()
        for name, io in plan.items():
            need = {t: sum(1 for other, oio in plan.items() if other != name and t in oio['sub'])
                    for t in io['pub']}
            spec = {'name': name, 'role': role_of(name), 'pub': io['pub'], 'sub': io['sub'],
                    'need': need, 'n_steps': n_steps, 'warmup': warmup, 'window': window,
                    'progress_every': PROGRESS_EVERY_STEPS, 'feedback': feedback}
            logs[name] = tempfile.TemporaryFile(mode='w+')
            procs[name] = p = subprocess.Popen(
                [sys.executable, '-m', 'quad_bringup.evaluate.ring_node', json.dumps(spec)],
                env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=logs[name],
                text=True, start_new_session=True)
            threading.Thread(target=_reader, args=(p.stdout, q, name), daemon=True).start()
        ready, results, finals, ended = set(), {}, {}, set()

        def wait_for(pred, what: str, limit: float):
            deadline = time.monotonic() + limit
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0:
                    raise RuntimeError(f'ring: {what} not within {limit:.0f} s '
                                       f'(ready {sorted(ready)}, done {sorted(results)})')
                try:
                    name, line = q.get(timeout=min(left, 0.5))
                except queue.Empty:
                    continue
                if line is None:
                    ended.add(name)
                    if name not in results:
                        logs[name].seek(0)
                        raise RuntimeError(f'ring: {name} exited (code {procs[name].wait()}) '
                                           f'before its last step: {logs[name].read()[-2000:]}')
                elif line == 'READY':
                    ready.add(name)
                elif line.startswith('RESULT '):
                    results[name] = json.loads(line[len('RESULT '):])
                elif line.startswith('FINAL '):
                    finals[name] = json.loads(line[len('FINAL '):])

        wait_for(lambda: ready == set(plan), 'every node ready', 60.0)
        startup = time.monotonic() - started
        procs[PLANT].stdin.write('GO\n')
        procs[PLANT].stdin.flush()
        wait_for(lambda: set(results) == set(plan), 'the last step', timeout_s)
        for p in procs.values():
            p.stdin.close()                 # the nodes report FINAL and exit
        # the FINAL lines, not the exits: a process may take its time in rclpy's shutdown
        # (seen once: 30 s were not enough); the block below stops it anyway
        wait_for(lambda: set(finals) | ended == set(plan), 'the final counts', 60.0)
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
                      startup_s=startup)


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


def main(argv=None) -> int:
    """python -m quad_bringup.evaluate.ring [--steps N] [--observers a,b]"""
    import argparse
    parser = argparse.ArgumentParser(description='the bare lockstep ring (quad bench floor)')
    parser.add_argument('--steps', type=int, default=4000)
    parser.add_argument('--observers', default=None, help='one configuration, e.g. smo')
    args = parser.parse_args(argv)
    configs = ([args.observers.split(',')] if args.observers else
               [['smo'], ['mlnn', 'shlnn', 'ekf', 'smo']])
    for observers in configs:
        result = run_ring(observers, n_steps=args.steps, warmup=min(200, args.steps // 5))
        print(f'ring {",".join(observers)}: {result.steps_per_s:.0f} steps/s = real-time '
              f'factor {result.real_time_factor:.2f} at 200 Hz ({result.timed_steps} steps '
              f'in {result.wall_s:.2f} s; start-up {result.startup_s:.1f} s)')
        print(format_counts(observers, observers[0], result))
        print('  CPU ms per step: ' + ', '.join(f'{n} {v:.3f}' for n, v in
                                                result.cpu_ms_per_step().items()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
