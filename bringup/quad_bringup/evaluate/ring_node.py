"""One process of the bare lockstep ring (quad_bringup.evaluate.ring): an rclpy node on the
EventsExecutor (quad_msgs_py.quadnode.make_executor) that does, per step, exactly the
publishes and takes of its graph node (the graph's topic names, the graph's QoS,
std_msgs/msg/Empty payloads; the recorder's progress an std_msgs/msg/Int64, the smallest
message that carries its step), in the graph's order, and nothing else: no numerics, no
conversions, no bag.

Run by ring.py as `python -m quad_bringup.evaluate.ring_node SPEC_JSON`; it prints `READY`
once each publisher matched the ring's subscribers of its topic and each subscription a
publisher, the plant starts at `GO` on stdin, every node prints `RESULT {json}` when it has
done its last step (its counts then) and, when its stdin closes, `FINAL {json}` (the
counts once what was still in flight arrived) and exits. Its DDS environment (ROS_DOMAIN_ID,
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) comes from the parent (launch.domain).
"""
from __future__ import annotations

import json
import sys
import threading
import time


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    spec = json.loads(argv[0])
    import rclpy
    from std_msgs.msg import Empty, Int64

    from quad_msgs_py import topics as T
    from quad_msgs_py.qos import qos_for
    from quad_msgs_py.quadnode import make_executor

    role, n_steps, warmup = spec['role'], int(spec['n_steps']), int(spec['warmup'])
    every, window = int(spec['progress_every']), int(spec['window'])
    rclpy.init()
    node = rclpy.create_node(spec['name'])
    msg_type = {t: (Int64 if t == T.SYNC_PROGRESS else Empty) for t in spec['pub'] + spec['sub']}
    empty = Empty()
    pubs = {t: node.create_publisher(msg_type[t], t, qos_for(t)) for t in spec['pub']}
    published = {t: 0 for t in spec['pub']}
    takes = {t: 0 for t in spec['sub']}
    state = {'k': -1, 'done': False, 'go': False, 'quit': False, 'progress': -1,
             't_warm': None, 'cpu_warm': None, 't_done': None, 'cpu_done': None,
             'published_progress': -1}

    def publish(topic, msg=empty):
        pubs[topic].publish(msg)
        published[topic] += 1

    def mark(k):
        """This node's own step k done: the warm-up mark, the end."""
        if k == warmup:
            state['t_warm'], state['cpu_warm'] = time.perf_counter(), time.process_time()
        if k == n_steps - 1 and not state['done']:
            state['t_done'], state['cpu_done'] = time.perf_counter(), time.process_time()
            state['done'] = True
            out = {'node': spec['name'], 'role': role, 'published': published, 'takes': takes,
                   'steps': n_steps, 'timed_steps': n_steps - 1 - warmup,
                   'wall_s': state['t_done'] - state['t_warm'],
                   'cpu_s': state['cpu_done'] - state['cpu_warm']}
            print('RESULT ' + json.dumps(out), flush=True)

    step_pubs = [t for t in spec['pub'] if t != T.SYNC_PROGRESS]
    estimates = [t for t in spec['sub'] if T.observer_from_topic(t) is not None]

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

    def read_stdin():
        for line in sys.stdin:
            if line.strip() == 'GO':
                state['go'] = True
            elif line.strip() == 'QUIT':
                break
        state['quit'] = True

    threading.Thread(target=read_stdin, daemon=True).start()
    executor = make_executor()
    executor.add_node(node)
    need = spec['need']
    ready = False
    try:
        while rclpy.ok() and not state['quit']:
            executor.spin_once(timeout_sec=0.01 if not ready or state['done'] else 0.05)
            if not ready:
                if (all(pubs[t].get_subscription_count() >= need[t] for t in pubs)
                        and all(s.get_publisher_count() >= 1 for s in subs)):
                    ready = True
                    print('READY', flush=True)
            elif role == 'plant' and state['go'] and state['k'] < 0:
                publish_step()
                react(None)
        # stdin closed: every node has done its last step; take what is still in flight
        # (the last progress, a late estimate), then report the final counts
        drain_until = time.monotonic() + 0.3
        while rclpy.ok() and time.monotonic() < drain_until:
            executor.spin_once(timeout_sec=0.05)
        print('FINAL ' + json.dumps({'published': published, 'takes': takes}), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
