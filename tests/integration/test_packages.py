"""The workspace: a stock colcon lists and builds every package."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from graphutil import HANG_WATCHDOG_S

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(shutil.which('colcon') is None, reason='colcon not in this environment')
def test_colcon_lists_and_builds_every_package(tmp_path):
    ws = ROOT / 'ros2_ws'
    listed = subprocess.run(['colcon', 'list', '--names-only', '--base-paths', str(ws / 'src')],
                            capture_output=True, text=True, check=True).stdout.split()
    assert sorted(listed) == ['quad_bringup', 'quad_msgs_py', 'quad_observers', 'quad_plant',
                              'quad_smc']
    build = subprocess.run(
        ['colcon', 'build', '--base-paths', str(ws / 'src'), '--build-base', str(tmp_path / 'build'),
         '--install-base', str(tmp_path / 'install'), '--event-handlers', 'console_direct-'],
        capture_output=True, text=True, cwd=tmp_path, timeout=HANG_WATCHDOG_S)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    for name in listed:
        assert (tmp_path / 'install' / name / 'share' / name / 'package.xml').exists()
        marker = tmp_path / 'install' / name / 'share' / 'ament_index' / 'resource_index' / 'packages' / name
        assert marker.exists()
    # the cores' default configurations are installed as package data (quad_bringup.config
    # assembles the run configuration from them)
    for name in ('quad_plant', 'quad_smc', 'quad_observers'):
        installed = list((tmp_path / 'install' / name).glob(f'lib/python*/site-packages/{name}/'
                                                            f'config/defaults.yaml'))
        assert len(installed) == 1, name
        source = ROOT / name / name / 'config' / 'defaults.yaml'
        assert installed[0].read_text() == source.read_text(), name
