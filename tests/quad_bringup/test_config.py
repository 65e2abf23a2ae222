"""The run configuration as a whole: the defaults assembled from quad_bringup's default.yaml
and the cores' own defaults (one home per section), and the command line (`quad config
show`, a bad configuration refused before any process starts, exit code 2). Each key's
checks: test_config_validation.py."""
from __future__ import annotations

from importlib import resources

import yaml
from graphutil import quad

from quad_bringup.config import config_dir, default_config, load_parameter_file, resolve
from quad_observers.registry import default_config as observer_defaults
from quad_plant.params import default_config as plant_defaults
from quad_smc.controller import default_config as controller_defaults

#: Each core's sections, in the order of the resolved configuration.
CORE_SECTIONS = {'quad_plant': ['vehicle', 'plant'], 'quad_smc': ['controller'],
                 'quad_observers': ['smo', 'mlnn', 'shlnn', 'ekf']}


def test_default_configuration_is_assembled_from_the_cores_defaults():
    """run (default.yaml), the cores' sections, training (default.yaml): every value from
    exactly one file, each core's from its own package data, in the resolved order."""
    own = load_parameter_file(config_dir() / 'default.yaml')
    assert list(own) == ['run', 'training']
    cores = {'quad_plant': plant_defaults(), 'quad_smc': controller_defaults(),
             'quad_observers': observer_defaults()}
    for package, sections in cores.items():
        assert list(sections) == CORE_SECTIONS[package]
        path = resources.files(package) / 'config' / 'defaults.yaml'
        assert sections == load_parameter_file(path), package      # the package data, as is
    cfg = default_config()
    assert list(cfg) == ['run', *(s for p in CORE_SECTIONS.values() for s in p), 'training']
    assert cfg == {**own, **cores['quad_plant'], **cores['quad_smc'], **cores['quad_observers']}
    # the paper's tables, each from its core: Table 2 (quad_plant), Table 3 (quad_smc, quad_observers)
    assert cfg['vehicle']['cases']['B']['mass'] == 1.7
    assert cfg['controller']['kp'][2] == 5.25
    assert cfg['mlnn']['learning_rate_hidden'] == 248.0
    # a fresh copy every time: changing one changes no later configuration
    cfg['plant']['actuator']['delay_s'] = 1.0
    assert default_config()['plant']['actuator']['delay_s'] == 0.025
    assert resolve()['plant']['actuator']['delay_s'] == 0.025


def test_bad_configuration_is_a_clear_error(tmp_path):
    proc = quad('fly', '--set', 'plant.actuator.delay_s=0.0123', '--out', tmp_path / 'x',
                check=False)
    assert proc.returncode == 2
    assert 'plant.actuator.delay_s' in proc.stderr and 'whole number of steps' in proc.stderr
    proc = quad('fly', '--set', 'plant.actuatr.delay_s=0.1', '--out', tmp_path / 'y', check=False)
    assert proc.returncode == 2 and "unknown configuration key 'plant.actuatr'" in proc.stderr
    proc = quad('fly', '--observers', 'Bad-Name', '--out', tmp_path / 'z', check=False)
    assert proc.returncode == 2 and 'invalid observer name' in proc.stderr
    assert not (tmp_path / 'x').exists()


def test_config_show_prints_the_resolved_parameter_file():
    proc = quad('config', 'show', '--case', 'C', '--set', 'plant.actuator.delay_s=0.05')
    cfg = yaml.safe_load(proc.stdout)
    assert cfg['run']['ros__parameters']['case'] == 'C'
    assert cfg['plant']['ros__parameters']['actuator']['delay_s'] == 0.05
    assert cfg['controller']['ros__parameters']['kp'][2] == 5.25      # Table 3, k_pz5
