"""Which nodes of a run share a process: `run.layout` (docs/protocol.md "Process layout").

ROS-free rules, used by the config validator, the launcher and the bench (here, beside the
validator, so that the in-process engine does not reach the launcher):
- `composed`: every node of the run in one container process (quad_bringup.launch.container:
  separate rclpy nodes, one context, one executor);
- `processes`: one process per node;
- explicit groups, `GROUP;GROUP;...`, each GROUP node names joined by `,` (e.g.
  `plant,controller,recorder;mlnn,shlnn,ekf,smo`): one process per group; a node no group
  names runs in a process of its own.

A node's behaviour never depends on the layout; only who shares a CPU thread (and so who a
slow callback delays) and what a signal to a process reaches.
"""
from __future__ import annotations

from quad_msgs_py.graph import CONTROLLER, PLANT, RECORDER, active_observers, is_replay

COMPOSED = 'composed'
PROCESSES = 'processes'
#: The name of a process that hosts more than one node (numbered when there are several).
CONTAINER = 'container'


def start_order(observers, replay: bool = False) -> list[str]:
    """The nodes of a graph with these observer nodes in start order: the recorder first,
    the plant (or a replay's player, node name `plant`) last; a replay has no controller."""
    return [RECORDER, *observers, *([] if replay else [CONTROLLER]), PLANT]


def run_nodes(cfg: dict) -> list[str]:
    """The run's nodes in start order (start_order)."""
    return start_order(active_observers(cfg), is_replay(cfg))


def process_groups(layout: str, nodes: list[str]) -> list[list[str]]:
    """The groups of `nodes` (in start order) that share a process, in start order: each
    group's nodes in the order of `nodes`, the groups ordered by their last node (so the
    plant's process starts last). ValueError for a layout that names an unknown node, a node
    twice, an empty group or is not a string."""
    if not isinstance(layout, str) or not layout.strip():
        raise ValueError(f'run.layout must be {COMPOSED!r}, {PROCESSES!r} or groups of node '
                         f'names ("plant,controller;smo;recorder"), got {layout!r}')
    layout = layout.strip()
    if layout == COMPOSED:
        return [list(nodes)]
    if layout == PROCESSES:
        return [[n] for n in nodes]
    named: list[str] = []
    groups = []
    for text in layout.split(';'):
        group = [n.strip() for n in text.split(',')]
        if not all(group):
            raise ValueError(f'run.layout {layout!r}: an empty group or name (groups are '
                             'separated by ";", names by ",")')
        for name in group:
            if name not in nodes:
                raise ValueError(f'run.layout {layout!r}: {name!r} is no node of this run '
                                 f'(its nodes: {", ".join(nodes)})')
            if name in named:
                raise ValueError(f'run.layout {layout!r}: {name!r} is in more than one group')
            named.append(name)
        groups.append(group)
    groups += [[n] for n in nodes if n not in named]
    position = {n: i for i, n in enumerate(nodes)}
    groups = [sorted(g, key=position.__getitem__) for g in groups]
    return sorted(groups, key=lambda g: position[g[-1]])


def process_name(group: list[str], index: int, n_containers: int) -> str:
    """A single node's process is named by its node; a container `container` (or
    `container_1`, `container_2`, ... when there are several)."""
    if len(group) == 1:
        return group[0]
    return CONTAINER if n_containers == 1 else f'{CONTAINER}_{index}'


def named_groups(layout: str, nodes: list[str]) -> list[tuple[str, list[str]]]:
    """(process name, its nodes) for each process of the layout, in start order."""
    groups = process_groups(layout, nodes)
    n_containers = sum(1 for g in groups if len(g) > 1)
    out, index = [], 0
    for group in groups:
        if len(group) > 1:
            index += 1
        out.append((process_name(group, index, n_containers), group))
    return out
