"""docs/api.md's worked example, run as it is written there (so it cannot rot): its
Python blocks, in order, in a fresh interpreter whose main module is no file (as a
notebook's), in a temporary folder. Then what it printed and wrote is checked against the
project's own readings of the same runs."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

from quad_bringup.evaluate.paired import compare_scores, format_compare_table

DOC = Path(__file__).resolve().parents[2] / 'docs' / 'api.md'
HANG_WATCHDOG_S = 900          # generous: a hang fails the test, speed is never asserted


README = DOC.parents[1] / 'README.md'


def example_code(path: Path = DOC, heading: str = '## Worked example') -> str:
    """The Python blocks of one section of a document, joined in order."""
    text = path.read_text()
    section = text[text.index(heading):]
    section = section[:section.index('\n## ', 1)]
    blocks = re.findall(r'```python\n(.*?)```', section, re.S)
    assert blocks, f'{path.name} "{heading}" has no python block'
    return '\n'.join(blocks)


def run_code(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND='Agg', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.run([sys.executable, '-c', code], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=HANG_WATCHDOG_S)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return proc


def test_the_worked_example_runs_as_written(tmp_path):
    code = example_code()
    assert "engine='inprocess'" in code and 'quad.compare(' in code
    proc = run_code(code, tmp_path)
    runs = tmp_path / 'runs'
    figure = runs / 'example-theta-error.png'
    assert figure.is_file() and figure.stat().st_size > 10_000
    # what it printed per case is what the run folders' score.json hold
    for case in 'AB':
        score = json.loads((runs / f'example-{case}' / 'score.json').read_text())
        assert (runs / f'example-{case}' / 'flight' / 'metadata.yaml').is_file()
        printed = {name: score['mse'][name]['theta'] for name in ('mlnn', 'smo')}
        assert f'{case} {printed}' in proc.stdout
    # and its comparison is that of the sweep's ten score.json files
    scores = [json.loads(p.read_text()) for p in sorted((runs / 'example-sweep').glob(
        '*-*-mlnn/score.json'))]
    assert len(scores) == 10
    expected = format_compare_table(compare_scores(scores, [('mlnn', 'smo')]))
    assert expected in proc.stdout


def test_the_readmes_example_runs_as_written(tmp_path):
    proc = run_code(example_code(README, '## Python API'), tmp_path)
    score = json.loads((tmp_path / 'runs' / 'a-1' / 'score.json').read_text())
    lines = proc.stdout.splitlines()
    assert lines[0] == '(4000,) (4000,)'
    assert float(lines[1]) == score['mse']['mlnn']['theta']
    assert '### Case B' in proc.stdout
    assert len(list((tmp_path / 'runs' / 'sweep').glob('*/score.json'))) == 10
