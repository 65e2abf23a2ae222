"""run.layout (quad_bringup.config.layout): which nodes share a process."""
import pytest

from quad_bringup.config import ConfigError, resolve
from quad_bringup.config.layout import named_groups, process_groups, run_nodes

NODES = ['recorder', 'mlnn', 'shlnn', 'ekf', 'smo', 'controller', 'plant']


def test_composed_and_processes():
    assert process_groups('composed', NODES) == [NODES]
    assert process_groups('processes', NODES) == [[n] for n in NODES]
    assert named_groups('composed', NODES) == [('container', NODES)]
    assert named_groups('processes', NODES)[0] == ('recorder', ['recorder'])


def test_groups_keep_start_order_and_unnamed_nodes_get_their_own():
    groups = named_groups('plant,controller,recorder;smo,mlnn', NODES)
    assert groups == [('shlnn', ['shlnn']), ('ekf', ['ekf']),
                      ('container_1', ['mlnn', 'smo']),
                      ('container_2', ['recorder', 'controller', 'plant'])]


@pytest.mark.parametrize('bad, words', [
    ('plant,foo', "'foo' is no node"), ('plant;plant', 'more than one group'),
    ('plant,;smo', 'an empty group'), ('', 'must be'), (3, 'must be')])
def test_bad_layouts(bad, words):
    with pytest.raises(ValueError, match=words):
        process_groups(bad, NODES)


def test_the_run_nodes_of_a_configuration():
    cfg = resolve(None, ['run.truth_oracle=true', 'controller.feedback=smo'], observers=['smo'])
    assert run_nodes(cfg) == ['recorder', 'smo', 'truth', 'controller', 'plant']
    cfg['run']['replay_source'] = 'x'
    assert run_nodes(cfg) == ['recorder', 'smo', 'truth', 'plant']


def test_the_configuration_refuses_a_bad_layout_or_fault():
    assert resolve(None, ['run.layout=plant,controller;smo'])['run']['layout']
    with pytest.raises(ConfigError, match="'kalman' is no node"):
        resolve(None, ['run.layout=plant,kalman'])
    with pytest.raises(ConfigError, match='run.faults'):
        resolve(None, ['run.faults=[{node: plant, at_s: 1, kind: melt}]'])
