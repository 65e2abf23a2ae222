"""`--seeds` of `quad sweep` and `quad study`: one parser (evaluate.sweep.parse_seeds)."""
from __future__ import annotations

import pytest

from quad_bringup.config import ConfigError
from quad_bringup.evaluate.sweep import parse_seeds


@pytest.mark.parametrize('text,seeds', [
    ('1-5', [1, 2, 3, 4, 5]), ('1,3,5', [1, 3, 5]), ('7', [7]), ('3-3', [3]),
    ('1-3,7', [1, 2, 3, 7]), (' 2 , 4 - 5 ', [2, 4, 5]), ('1,,2,', [1, 2]), (5, [5]),
    ('0-2', [0, 1, 2]),
])
def test_accepted(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize('text,why', [
    ('', 'no seeds'), (',', 'no seeds'), ('a', "'a' is neither a seed nor a range"),
    ('1-', "'1-' is neither"), ('-3', "'-3' is neither"), ('1-2-3', "'1-2-3' is neither"),
    ('1.5', "'1.5' is neither"), ('5-1', "range '5-1' runs from high to low"),
    ('1,2,1', '1 given twice'), ('1-3,2-4', '2, 3 given twice'),
])
def test_refused_with_the_reason(text, why):
    with pytest.raises(ConfigError, match='--seeds') as err:
        parse_seeds(text)
    assert why in str(err.value), str(err.value)
