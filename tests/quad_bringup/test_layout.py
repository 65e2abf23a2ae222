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


@pytest.mark.parametrize('args, words', [(['recorder', 'nan'], 'publishes none'),
                                         (['smo', 'explode'], "unknown fault kind 'explode'"),
                                         (['smo', 'silent', '--for', '1'], 'only a stall')])
def test_quad_fault_refuses_a_malformed_request_before_it_looks_for_a_run(args, words, capsys):
    from quad_bringup.cli import main
    assert main(['fault', *args, '--run', '/nonexistent']) == 2
    assert words in capsys.readouterr().err


def test_blocked_callbacks_quotes_a_container_log(tmp_path):
    """The launcher's hang-watchdog reason names the callback holding a container."""
    import subprocess
    import sys
    from quad_bringup.launch.launcher import blocked_callbacks
    from quad_bringup.launch.processes import NodeProcess
    log = tmp_path / 'container.log'
    log.write_text('[INFO] ...\nBLOCKED {"node": "smo", "callback": "on_measurement '
                   '(/quad/measurement)", "held_s": 61.2}\n')
    alive = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])
    try:
        container = NodeProcess('container', [], alive, log, ('recorder', 'smo', 'plant'))
        alone = NodeProcess('ekf', [], alive, log)
        reason = blocked_callbacks([container, alone])
    finally:
        alive.kill()
        alive.wait()
    assert reason == ("; smo's callback on_measurement (/quad/measurement) holds process "
                      "container (recorder, smo, plant): 61.2 s when last reported")
