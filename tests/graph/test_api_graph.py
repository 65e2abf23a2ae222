"""The Python API on the graph engine (docs/api.md): `fly(...)` with the options of a
`quad fly` gives the same score.json as that command, and the same numbers as the
in-process engine (the graph's `plant` section aside: what the plant node reports of its
own timing). The API runs in a fresh interpreter, as a user's script would."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from graphutil import HANG_WATCHDOG_S, fly

pytestmark = pytest.mark.graph

OPTIONS = ['--case', 'C', '--seed', '2', '--duration', '3', '--observers', 'mlnn,smo',
           '--feedback', 'smo', '--set', 'smo.k1=[4, 4, 4, 4, 4, 4]']
SCRIPT = '''
import json, sys
from quad_bringup import api as quad
flight = quad.fly(case='C', seed=2, duration=3, observers='mlnn,smo', feedback='smo',
                  set={'smo.k1': [4, 4, 4, 4, 4, 4]}, out=sys.argv[1], quiet=True)
in_process = quad.fly(case='C', seed=2, duration=3, observers='mlnn,smo', feedback='smo',
                      set={'smo.k1': [4, 4, 4, 4, 4, 4]}, engine='inprocess', no_bag=True)
print(json.dumps({'graph': flight.score(), 'outcome': flight.outcome,
                  'launch_outcome': flight.launch.outcome, 'inprocess': in_process.score(),
                  'wind_rows': len(flight.wind), 'steps': len(flight.t),
                  'loaded': quad.load(sys.argv[1]).score()}, sort_keys=True))
'''


def test_fly_on_the_graph_is_quad_fly(tmp_path):
    command = fly(tmp_path / 'cli', *OPTIONS)['score']
    proc = subprocess.run([sys.executable, '-c', SCRIPT, str(tmp_path / 'api')],
                          capture_output=True, text=True, timeout=HANG_WATCHDOG_S,
                          env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    assert proc.returncode == 0, proc.stderr[-4000:]
    got = json.loads(proc.stdout)
    written = json.loads((tmp_path / 'api' / 'score.json').read_text())
    assert got['graph'] == written == got['loaded']
    assert written == command
    assert got['outcome'] == got['launch_outcome'] == 'completed'
    assert got['wind_rows'] == got['steps'] == 600            # the bag's plant series
    assert (tmp_path / 'api' / 'graph.json').is_file()
    for score in (got['inprocess'], written):
        score.pop('plant')
    assert got['inprocess'] == written
