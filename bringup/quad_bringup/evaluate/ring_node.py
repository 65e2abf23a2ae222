"""One process of the bare lockstep ring (quad_bringup.evaluate.ring): one or more rclpy
nodes on one EventsExecutor (quad_msgs_py.quadnode.make_executor; one context), each doing,
per step, exactly the publishes and takes of its graph node (the graph's topic names, the
graph's QoS, std_msgs/msg/Empty payloads; the recorder's progress an std_msgs/msg/Int64, the
smallest message that carries its step), in the graph's order, and nothing else: no
numerics, no conversions, no bag.

Run by ring.py as `python -m quad_bringup.evaluate.ring_node SPECS_JSON` (a list of node
specs, one node each, all in this process; a single spec object is one node). Its stdout,
one line per event and node:
  `READY NAME`          node NAME's publishers each matched the ring's subscribers of its
                        topic and its subscriptions each a publisher;
  `RESULT NAME {json}`  NAME has done its last step (its counts then, its timing);
  `PROCESS {json}`      every node of this process has done its last step: the process's
                        CPU and wall seconds from the first of its nodes to reach the
                        warm-up step to the last of them to do its last step (nodes sharing
                        a process share its CPU: this is the CPU to report);
  `FINAL NAME {json}`   once stdin closes: NAME's counts once what was still in flight
                        arrived; then the process exits.
The plant starts at `GO` on stdin. Its DDS environment (ROS_DOMAIN_ID,
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) comes from the parent (launch.domain).
"""
from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable


def emit(kind: str, name: str | None = None, payload=None):
    print(' '.join([kind] + ([name] if name else []) +
                   ([json.dumps(payload)] if payload is not None else [])), flush=True)


class ProcessClock:
    """The process's CPU and wall over its nodes' timed steps (PROCESS line)."""

    def __init__(self, n_nodes: int, timed_steps: int):
        self.n_nodes, self.timed_steps = n_nodes, timed_steps
        self.warm = None
        self.done = 0

    def warm_mark(self):
        if self.warm is None:
            self.warm = (time.perf_counter(), time.process_time())

    def done_mark(self):
        self.done += 1
        if self.done == self.n_nodes:
            wall, cpu = time.perf_counter() - self.warm[0], time.process_time() - self.warm[1]
            emit('PROCESS', payload={'cpu_s': cpu, 'wall_s': wall,
                                     'timed_steps': self.timed_steps})


@dataclass
class RingNode:
    node: Any                           # the rclpy node
    state: dict
    matched: Callable[[], bool]         # every publisher and subscription matched
    start: Callable[[], None]           # the first step (the plant's, at GO; others: none)
    final: Callable[[], None]           # print the FINAL line


def make_ring_node(spec: dict, clock: ProcessClock) -> RingNode:
    """The ring node of one spec (its publishers, subscriptions and per-step rule)."""
    import rclpy
    from std_msgs.msg import Empty, Int64

    from quad_msgs_py import topics as T
    from quad_msgs_py.qos import qos_for

    name, role = spec['name'], spec['role']
    n_steps, warmup = int(spec['n_steps']), int(spec['warmup'])
    every, window = int(spec['progress_every']), int(spec['window'])
    node = rclpy.create_node(name)
    msg_type = {t: (Int64 if t == T.SYNC_PROGRESS else Empty) for t in spec['pub'] + spec['sub']}
    empty = Empty()
    pubs = {t: node.create_publisher(msg_type[t], t, qos_for(t)) for t in spec['pub']}
    published = {t: 0 for t in spec['pub']}
    takes = {t: 0 for t in spec['sub']}
    state = {'k': -1, 'done': False, 'progress': -1, 'published_progress': -1,
             't_warm': None, 'cpu_warm': None}

    def publish(topic, msg=empty):
        pubs[topic].publish(msg)
        published[topic] += 1

    def mark(k):
        """This node's own step k done: the warm-up mark, the end."""
        if k == warmup:
            state['t_warm'], state['cpu_warm'] = time.perf_counter(), time.process_time()
            clock.warm_mark()
        if k == n_steps - 1 and not state['done']:
            t_done, cpu_done = time.perf_counter(), time.process_time()
            state['done'] = True
            # cpu_s: this process's CPU over this node's timed steps (all of the process's
            # nodes' CPU when it shares the process: see PROCESS)
            emit('RESULT', name, {'node': name, 'role': role, 'published': published,
                                  'takes': takes, 'steps': n_steps,
                                  'timed_steps': n_steps - 1 - warmup,
                                  'wall_s': t_done - state['t_warm'],
                                  'cpu_s': cpu_done - state['cpu_warm']})
            clock.done_mark()

    step_pubs = [t for t in spec['pub'] if t != T.SYNC_PROGRESS]
    estimates = [t for t in spec['sub'] if T.observer_from_topic(t) is not None]

    start = None
    if role == 'plant':
        def publish_step():
            state['k'] += 1
            for t in step_pubs:             # measurement first, as the plant node does
                publish(t)
            if state['k'] == warmup:
                mark(warmup)

        def react(_topic):
            # lockstep: step k+1 once rotor_cmd_k, every estimate k and the recorder's
            # progress >= k - window are in (quad_plant.barrier.LockstepBarrier)
            while not state['done'] and state['k'] >= 0:
                k = state['k']
                if (takes[T.ROTOR_CMD] <= k or any(takes[t] <= k for t in estimates)
                        or state['progress'] < k - window):
                    return
                if k == n_steps - 1:
                    return mark(k)
                publish_step()

        def start():
            if state['k'] < 0:
                publish_step()
                react(None)
    elif role == 'controller':
        feedback = T.estimate_topic(spec['feedback'])

        def react(topic):
            # computes on the feedback observer's estimate; hears (takes) every estimate
            while takes[feedback] > state['k'] + 1:      # estimate k in: u_k
                state['k'] += 1
                for t in step_pubs:         # rotor_cmd, control, reference
                    publish(t)
                mark(state['k'])
    elif role == 'observer':
        oracle = T.TRUTH in takes

        def react(_topic):
            while True:
                k = state['k'] + 1
                ready = (takes[T.TRUTH] > k if oracle else
                         takes[T.MEASUREMENT] > k and takes[T.CONTROL] >= k)   # y_k, u_{k-1}
                if not ready or k >= n_steps:
                    return
                state['k'] = k
                for t in step_pubs:
                    publish(t)
                mark(k)
    elif role == 'recorder':
        counted = [t for t in spec['sub'] if t != T.SYNC_PROGRESS]

        def react(_topic):
            progress = min(takes[t] for t in counted) - 1
            if progress > state['k']:
                for k in range(state['k'] + 1, progress + 1):
                    state['k'] = k
                    mark(k)
            last = state['published_progress']
            # quad_bringup.record.recorder_node: every PROGRESS_EVERY_STEPS, and the last step
            if progress > last and (progress > last + every - 1 or progress == n_steps - 1):
                state['published_progress'] = progress
                publish(T.SYNC_PROGRESS, Int64(data=progress))
    else:
        raise SystemExit(f'unknown ring role {role!r}')

    def on_message(topic, msg):
        takes[topic] += 1
        if topic == T.SYNC_PROGRESS:
            state['progress'] = max(state['progress'], msg.data)
        react(topic)

    subs = [node.create_subscription(msg_type[t], t, lambda m, t=t: on_message(t, m), qos_for(t))
            for t in spec['sub']]
    need = spec['need']

    def matched() -> bool:
        return (all(pubs[t].get_subscription_count() >= need[t] for t in pubs)
                and all(s.get_publisher_count() >= 1 for s in subs))

    def final():
        emit('FINAL', name, {'published': published, 'takes': takes})

    return RingNode(node, state, matched, start or (lambda: None), final)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    specs = json.loads(argv[0])
    specs = [specs] if isinstance(specs, dict) else list(specs)
    import rclpy

    from quad_msgs_py.quadnode import make_executor

    rclpy.init()
    clock = ProcessClock(len(specs), int(specs[0]['n_steps']) - 1 - int(specs[0]['warmup']))
    ring_nodes = {spec['name']: make_ring_node(spec, clock) for spec in specs}
    flags = {'go': False, 'quit': False}

    def read_stdin():
        for line in sys.stdin:
            if line.strip() == 'GO':
                flags['go'] = True
            elif line.strip() == 'QUIT':
                break
        flags['quit'] = True

    threading.Thread(target=read_stdin, daemon=True).start()
    executor = make_executor()
    for r in ring_nodes.values():
        executor.add_node(r.node)
    unmatched = set(ring_nodes)
    started = False
    try:
        while rclpy.ok() and not flags['quit']:
            idle = unmatched or all(r.state['done'] for r in ring_nodes.values())
            executor.spin_once(timeout_sec=0.01 if idle else 0.05)
            for name in sorted(unmatched):
                if ring_nodes[name].matched():
                    unmatched.discard(name)
                    emit('READY', name)
            if flags['go'] and not started and not unmatched:
                started = True
                for r in ring_nodes.values():
                    r.start()
        # stdin closed: every node has done its last step; take what is still in flight
        # (the last progress, a late estimate), then report the final counts
        drain_until = time.monotonic() + 0.3
        while rclpy.ok() and time.monotonic() < drain_until:
            executor.spin_once(timeout_sec=0.05)
        for r in ring_nodes.values():
            r.final()
    except KeyboardInterrupt:
        pass
    finally:
        for r in ring_nodes.values():
            r.node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
