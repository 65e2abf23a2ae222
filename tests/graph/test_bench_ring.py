"""The bare lockstep ring of `quad bench` (quad_bringup.evaluate.ring): its nodes run the
graph's per-step publishes and takes to the last step and count them as the graph plan says,
in every process layout (one process per node, all composed in one, groups). Never asserts
speed (tests never do)."""
from __future__ import annotations

import pytest

from quad_bringup.evaluate import ring
from quad_msgs_py import topics as T
from quad_msgs_py.graph import graph_plan

pytestmark = pytest.mark.graph

STEPS = 300


def test_count_table_follows_the_graph_plan():
    smo = ring.count_table(['smo'], 'smo')
    assert smo['plant'] == {'publishes': 5.0, 'takes': pytest.approx(2.1)}
    assert smo['controller'] == {'publishes': 3.0, 'takes': 1.0}
    assert smo['smo'] == {'publishes': 1.0, 'takes': 2.0}
    assert smo['recorder'] == {'publishes': pytest.approx(0.1), 'takes': 9.0}
    assert smo['total'] == {'publishes': pytest.approx(9.1), 'takes': pytest.approx(14.1)}
    four = ring.count_table(['mlnn', 'shlnn', 'ekf', 'smo'], 'mlnn')
    assert four['total'] == {'publishes': pytest.approx(12.1), 'takes': pytest.approx(29.1)}
    assert four['recorder']['takes'] == 12.0
    # the oracle takes the truth, never y or u
    oracle = ring.ring_plan(['smo', 'truth'], 'smo')['truth']
    assert oracle == {'pub': [T.estimate_topic('truth')], 'sub': [T.TRUTH]}
    # every ring topic of a node is one of its graph plan's topics
    plan = graph_plan(['smo'], 'smo')
    for name, io in ring.ring_plan(['smo'], 'smo').items():
        assert set(io['pub']) <= plan[name]['pub'] and set(io['sub']) <= plan[name]['sub']
    assert ring.ring_plan(['smo'], 'smo')['plant']['pub'][0] == T.MEASUREMENT


DEFAULT = ['mlnn', 'shlnn', 'ekf', 'smo']


def check_counts(result, observers):
    """Every node did every step, and its publishes and takes are the plan's."""
    plan = ring.ring_plan(observers, observers[0])
    assert set(result.nodes) == set(plan)
    assert result.timed_steps == STEPS - 1 - 50
    assert result.wall_s > 0 and result.steps_per_s > 0
    for name, io in plan.items():
        node = result.nodes[name]
        assert node['steps'] == STEPS
        for topic in io['pub']:
            want = STEPS // ring.PROGRESS_EVERY_STEPS if topic == T.SYNC_PROGRESS else STEPS
            assert node['published'][topic] == want, (name, topic)
        for topic in io['sub']:
            # (the counts at exit: everything sent has arrived)
            want = STEPS // ring.PROGRESS_EVERY_STEPS if topic == T.SYNC_PROGRESS else STEPS
            assert node['takes'][topic] == want, (name, topic)
    measured = result.counts()
    expected = ring.count_table(observers, observers[0])
    for name in plan:
        assert measured[name]['publishes'] == pytest.approx(expected[name]['publishes'])
        assert measured[name]['takes'] == pytest.approx(expected[name]['takes'])
    # CPU is reported per process, for every process
    assert set(result.cpu_ms_per_step_by_process()) == set(result.processes)
    assert result.cpu_ms_per_step_total() == pytest.approx(
        sum(result.cpu_ms_per_step_by_process().values()))
    assert 'plant' in ring.format_counts(observers, observers[0], result)


def groups(result) -> list[list[str]]:
    """The processes' node sets, order-free."""
    assert sorted(n for g in result.processes.values() for n in g) == sorted(result.nodes)
    return sorted(sorted(g) for g in result.processes.values())


@pytest.mark.parametrize('layout', ['processes', 'composed'])
@pytest.mark.parametrize('observers', [['smo'], DEFAULT], ids=['smo', 'default'])
def test_ring_runs_and_counts(observers, layout):
    result = ring.run_ring(observers, observers[0], n_steps=STEPS, warmup=50, timeout_s=180,
                           layout=layout)
    check_counts(result, observers)
    plan = ring.ring_plan(observers, observers[0])
    if layout == 'processes':
        assert result.processes == {name: [name] for name in plan}
    else:
        assert groups(result) == [sorted(plan)]


def test_ring_in_groups_counts_and_maps_the_processes():
    """Named groups share a process; a node no group names (ekf, smo) gets its own."""
    result = ring.run_ring(DEFAULT, 'mlnn', n_steps=STEPS, warmup=50, timeout_s=180,
                           layout='plant,controller;mlnn,shlnn;recorder')
    check_counts(result, DEFAULT)
    assert groups(result) == sorted([['controller', 'plant'], ['mlnn', 'shlnn'], ['recorder'],
                                     ['ekf'], ['smo']])
    assert result.processes['recorder'] == ['recorder']
    mixed = ring.mixed_layout(DEFAULT)
    assert mixed == 'plant,controller,recorder;mlnn,shlnn,ekf,smo'


@pytest.mark.parametrize('layout, named', [('plant,nobody;recorder', 'nobody'),
                                           ('plant,smo;smo', 'smo'), ('', 'layout')])
def test_a_bad_layout_is_refused(layout, named):
    with pytest.raises(ValueError, match=named):
        ring.run_ring(['smo'], 'smo', n_steps=STEPS, warmup=50, layout=layout)
