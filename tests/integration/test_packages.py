"""The workspace: a stock colcon lists and builds every package, in the layout `ros2 run` uses.

One colcon build per module (tests/colconutil.py's `colcon_ws` fixture); the tests read its
install space. The graph started by hand from it: tests/graph/test_by_hand_graph.py.
"""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

from colconutil import (IMPORT_PROBE, PACKAGES, ROOT, built, colcon_ws, install_environment,  # noqa: F401
                         needs_colcon, run_probed, under)
from graphutil import HANG_WATCHDOG_S


#: Every executable the install offers `ros2 run PACKAGE EXECUTABLE`: (package, executable,
#: the module its entry point is in, an option its --help must show).
EXECUTABLES = [
    ('quad_plant', 'plant_node', 'quad_plant.node', '--config'),
    ('quad_observers', 'observer_node', 'quad_observers.node', '--name'),
    ('quad_smc', 'controller_node', 'quad_smc.node', '--config'),
    ('quad_bringup', 'recorder_node', 'quad_bringup.record.recorder_node', '--metadata'),
    ('quad_bringup', 'player_node', 'quad_bringup.record.player_node', '--config'),
    ('quad_bringup', 'container_node', 'quad_bringup.launch.container', '--nodes'),
    ('quad_bringup', 'quad', 'quad_bringup.cli', 'fly'),
]


@needs_colcon
def test_colcon_lists_and_builds_every_package(colcon_ws):
    assert sorted(colcon_ws.listed) == PACKAGES
    install = built(colcon_ws)
    for name in colcon_ws.listed:
        assert (install / name / 'share' / name / 'package.xml').exists()
        marker = install / name / 'share' / 'ament_index' / 'resource_index' / 'packages' / name
        assert marker.exists()
    # the cores' default configurations are installed as package data (quad_bringup.config
    # assembles the run configuration from them)
    for name in ('quad_plant', 'quad_smc', 'quad_observers'):
        installed = list((install / name).glob(f'lib/python*/site-packages/{name}/'
                                               f'config/defaults.yaml'))
        assert len(installed) == 1, name
        source = ROOT / name / name / 'config' / 'defaults.yaml'
        assert installed[0].read_text() == source.read_text(), name


@needs_colcon
def test_every_node_executable_runs_from_the_install_where_ros2_run_looks(colcon_ws, tmp_path):
    """install/<pkg>/lib/<pkg>/<exe>, executable, found through the ament index the way
    `ros2 run` finds it (get_package_prefix(pkg)/lib/pkg/exe); each runs `--help` in the
    install's environment, away from the source tree, and imports the installed modules (not
    the venv's editable installs of the same packages, which point at the source tree)."""
    install = built(colcon_ws)
    for pkg, exe, _, _ in EXECUTABLES:
        path = install / pkg / 'lib' / pkg / exe
        assert path.is_file(), f'{path} missing; lib/{pkg}: ' + str(
            sorted(p.name for p in path.parent.glob('*')) if path.parent.exists() else 'absent')
        assert path.stat().st_mode & stat.S_IXUSR and os.access(path, os.X_OK), path
        assert not (install / pkg / 'bin' / exe).exists(), f'{exe} also in bin/'
    probe_dir = tmp_path / 'probe'
    probe_dir.mkdir()
    (probe_dir / 'sitecustomize.py').write_text(IMPORT_PROBE)
    cwd = tmp_path / 'cwd'                  # not the source tree
    cwd.mkdir()
    env = install_environment(install, probe_dir)

    # ros2 run's lookup (ros2pkg.api.get_executable_path): the package's prefix in the ament
    # index, then lib/<package>/<executable>. The venv registers the same packages in its own
    # index (ros2_ws/run), later on AMENT_PREFIX_PATH: the install's prefixes must win.
    lookup = subprocess.run(
        [sys.executable, '-c', 'import json, sys\n'
         'from ament_index_python.packages import get_package_prefix\n'
         'print(json.dumps({p: get_package_prefix(p) for p in sys.argv[1:]}))', *PACKAGES],
        capture_output=True, text=True, cwd=cwd, env={**env, 'QUAD_IMPORT_PROBE': os.devnull},
        timeout=HANG_WATCHDOG_S)
    assert lookup.returncode == 0, lookup.stderr[-3000:]
    prefixes = json.loads(lookup.stdout)
    assert prefixes == {p: str(install / p) for p in PACKAGES}, prefixes

    for pkg, exe, entry_module, option in EXECUTABLES:
        path = Path(prefixes[pkg]) / 'lib' / pkg / exe
        done, imported = run_probed([str(path), '--help'], env, cwd, tmp_path / f'{exe}.json')
        assert done.returncode == 0, (exe, done.stdout[-2000:], done.stderr[-3000:])
        assert done.stdout.startswith(f'usage: {exe}'), (exe, done.stdout[:500])
        assert option in done.stdout, (exe, done.stdout)
        assert imported is not None, (exe, 'the import probe did not run', done.stderr[-2000:])
        modules = imported['modules']
        assert under(modules.get(entry_module), install / pkg), (exe, modules.get(entry_module))
        from_elsewhere = {m: f for m, f in modules.items()
                          if f is not None and not under(f, install)}
        assert not from_elsewhere, (exe, from_elsewhere)

    # The probe tells the copies apart: without the install on PYTHONPATH the same script
    # imports the venv's editable install, from the source tree.
    venv_only = {**env, 'PYTHONPATH': str(probe_dir)}
    done, imported = run_probed([str(install / 'quad_plant' / 'lib' / 'quad_plant' / 'plant_node'),
                                  '--help'], venv_only, cwd, tmp_path / 'control.json')
    assert done.returncode == 0, done.stderr[-3000:]
    assert under(imported['modules']['quad_plant.node'], ROOT / 'quad_plant'), imported['modules']
