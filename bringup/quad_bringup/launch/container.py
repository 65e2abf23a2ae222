"""The container: several nodes of a run in one process (docs/protocol.md "Process layout").

    container_node --config RUN/config.json --nodes plant,controller,smo,recorder \
        [--out BAG_DIR --metadata RUN/run_metadata.json [--foxglove HOST:PORT]] \
        [--exit-with recorder] --ros-args --params-file RUN/params.yaml

Each node is the same class its own executable starts (quad_plant.node.PlantNode, ...), with
its own name, topics, QoS, parameters (its section of params.yaml), services and
/diagnostics, built from its own copy of the configuration; they share one rclpy context and
one executor (the EventsExecutor, as every node process). Nothing about a node depends on
its process: each finishes on its own rule and is then destroyed (an observer stopped in
flight leaves the container, which goes on); the container exits when every node it hosts
has finished, when a node named by --exit-with has (the launcher names the recorder: the
bag is complete, the run is over), or on SIGINT/SIGTERM. At the end the nodes' last words
(on_shutdown) run in reverse start order: the producers first, the recorder, which closes
its bag, last.

A CallbackWatch (quad_msgs_py.callbacks) names a callback that holds the container's thread
for more than BLOCKED_REPORT_S in the process log (`BLOCKED {"node", "callback", "held_s"}`),
which the launcher quotes when its hang watchdog fires.
"""
from __future__ import annotations

import argparse
import copy

from quad_msgs_py import callbacks
from quad_msgs_py.graph import CONTROLLER, PLANT, RECORDER, is_replay
from quad_msgs_py.quadnode import load_run_config, spin_nodes


#: A callback holding the container's thread longer than this is named in its log (every
#: node of the process waits meanwhile; the plant's lockstep timeout is run.timeout_s, 2 s).
BLOCKED_REPORT_S = 1.0


def node_factory(name: str, config: dict, args):
    """A function that creates node `name` of the run as its own executable would."""
    config = copy.deepcopy(config)          # each node its own (live changes merge into it)
    if name == PLANT and is_replay(config):
        from ..record.player_node import PlayerNode
        return lambda: PlayerNode(config)
    if name == PLANT:
        from quad_plant.node import PlantNode
        return lambda: PlantNode(config)
    if name == CONTROLLER:
        from quad_smc.node import ControllerNode
        return lambda: ControllerNode(config)
    if name == RECORDER:
        if not args.out or not args.metadata:
            raise SystemExit('container_node: the recorder needs --out and --metadata')
        from ..record.recorder_node import RecorderNode
        metadata = load_run_config(args.metadata)
        return lambda: RecorderNode(config, args.out, metadata, args.foxglove)
    from quad_observers.node import ObserverNode
    class_spec = (config['run'].get('observer_classes') or {}).get(name)
    return lambda: ObserverNode(config, name, class_spec, False)


def parse_arguments(argv=None):
    parser = argparse.ArgumentParser(
        description='quadsitl container: several nodes of a run in one process, one executor')
    parser.add_argument('--config', required=True, help='resolved run configuration (JSON)')
    parser.add_argument('--nodes', required=True,
                        help='comma-separated node names, in start order (e.g. '
                             'recorder,smo,controller,plant)')
    parser.add_argument('--out', help="the recorder's bag directory to create")
    parser.add_argument('--metadata', help="the recorder's run metadata (JSON)")
    parser.add_argument('--foxglove', metavar='HOST:PORT',
                        help="the recorder's Foxglove live view (docs/live-view.md)")
    parser.add_argument('--exit-with', default='', metavar='NODES',
                        help='exit once any of these nodes has finished (the launcher: '
                             'recorder)')
    return parser.parse_known_args(argv)


def main(argv=None):
    args, ros_args = parse_arguments(argv)
    config = load_run_config(args.config)
    names = [n.strip() for n in args.nodes.split(',') if n.strip()]
    if not names or len(set(names)) != len(names):
        raise SystemExit(f'container_node: --nodes {args.nodes!r}: give each node once')
    factories = [node_factory(name, config, args) for name in names]
    watch = callbacks.CallbackWatch(report_after_s=BLOCKED_REPORT_S)
    callbacks.ACTIVE = watch.start()
    try:
        spin_nodes(factories, ros_args,
                   exit_with={n for n in args.exit_with.split(',') if n})
    finally:
        watch.stop()
        callbacks.ACTIVE = None


if __name__ == '__main__':
    main()
