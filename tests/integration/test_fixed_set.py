"""The fixed set (docs/testing.md "Numbers never change"), as a test: cases A, B, C x seeds
1-2, 20 s, the default graph, flown in process on the lean path, must give score.json files
byte-identical to tests/data/fixed-set/ (re-baselined once, by issue 23's compiled kernels:
docs/performance.md). A change that moves a number fails here; one that means to writes the
new files with `python tests/integration/test_fixed_set.py` and says so in its note. The
graph in both layouts and the in-process engine with its bag give these same files (the
graph's `plant` section aside): tests/graph/test_layouts.py, tests/integration/
test_score_in_memory.py."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from quad_bringup.config import resolve
from quad_bringup.evaluate.sweep import score_in_memory

FIXED_SET = Path(__file__).resolve().parents[1] / 'data' / 'fixed-set'
FLIGHTS = [(case, seed) for case in ('A', 'B', 'C') for seed in (1, 2)]


def score_text(case: str, seed: int) -> str:
    """score.json of the flight, as the run folder holds it (write_score_files)."""
    score = score_in_memory(resolve(None, [], case=case, seed=seed, duration_s=20.0))
    return json.dumps(score, indent=1, sort_keys=True) + '\n'


def path_of(case: str, seed: int) -> Path:
    return FIXED_SET / f'{case}-{seed}-mlnn.score.json'


@pytest.mark.parametrize('case,seed', FLIGHTS)
def test_the_fixed_set_gives_its_score_json_byte_for_byte(case, seed):
    expected = path_of(case, seed).read_text()
    got = score_text(case, seed)
    if got != expected:
        moved = sorted(k for k, v in json.loads(got).items() if json.loads(expected).get(k) != v)
        raise AssertionError(f'{case}-{seed}: score.json changed in {moved} (docs/testing.md '
                             '"Numbers never change")')


if __name__ == '__main__':          # re-baseline: only for a change that means to move them
    for case, seed in FLIGHTS:
        path_of(case, seed).write_text(score_text(case, seed))
        print(f'wrote {path_of(case, seed)}', file=sys.stderr)
