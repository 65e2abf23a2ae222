"""The golden open-loop data of the numerics (tests/data/golden, docs/testing.md "Numerics:
golden data") and the one comparison the golden tests make: every step within 1e-12 of the
frozen implementation's output, relative to max(1, |value|), and whether it is bit-identical
(recorded in the test's user properties; run with -s to see it printed)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).resolve().parent / 'data' / 'golden'
CASES = ('A', 'B')
TOLERANCE = 1e-12


def load_case(case: str) -> tuple[dict, dict]:
    """(the resolved configuration, {key: array}) of golden case `case`."""
    cfg = json.loads((GOLDEN / f'case_{case}.config.json').read_text())
    with np.load(GOLDEN / f'case_{case}.npz') as data:
        arrays = {key: data[key] for key in data.files}
    return cfg, arrays


def assert_matches_golden(label: str, outputs: dict, golden: dict, record_property) -> None:
    """outputs[key] against golden[key] for every key of outputs, step by step."""
    report = {}
    for key, got in outputs.items():
        expected = golden[key]
        assert got.shape == expected.shape, key
        assert np.all(np.isfinite(got)), key
        difference = np.abs(got - expected)
        scaled = float(np.max(difference / np.maximum(1.0, np.abs(expected))))
        exact = bool(np.array_equal(got, expected))
        report[key] = (exact, scaled, difference)
        record_property(f'{key}_bit_identical', exact)
        record_property(f'{key}_max_scaled_difference', scaled)
    print(f'\n{label} vs golden (bit-identical, max scaled difference):')
    for key, (exact, scaled, _) in report.items():
        print(f'  {key:24s} {exact!s:5s} {scaled:.3g}')
    for key, (exact, scaled, difference) in report.items():
        if scaled > TOLERANCE:
            step = int(np.argwhere(difference / np.maximum(1.0, np.abs(golden[key]))
                                   > TOLERANCE)[0][0])
            raise AssertionError(f'{label} {key}: first off at step {step}; max scaled '
                                 f'difference {scaled:.3g} > {TOLERANCE} (bit identical {exact})')
