"""Search spaces declared by observer classes (quad_observers.search, docs/tuning.md)."""
import pytest

from quad_observers.registry import default_config, load_class
from quad_observers.search import (POSITION_ANGLE, SearchParam, SearchSpaceError, defaults_point,
                                   dimensions, search_space_of, section_overlay)


@pytest.mark.parametrize('name, size', [('smo', 16), ('ekf', 5), ('mlnn', 7), ('shlnn', 7)])
def test_builtin_spaces_hold_their_configured_setting(name, size):
    space = search_space_of(load_class(name))
    dims = dimensions(space)
    assert len(dims) == size
    section = default_config()[name]
    point = defaults_point(space, section)
    assert point is not None, 'the configured setting is a point of the space (trial 0)'
    overlay = section_overlay(space, point, section)
    assert all(overlay[key] == section[key] for key in overlay)


def test_groups_set_every_element_of_their_group():
    space = [SearchParam('gain', 0.1, 10.0, log=True, shape=6, groups=POSITION_ANGLE),
             SearchParam('tau', 0.0, 1.0)]
    assert [d.name for d in dimensions(space)] == ['gain[pos]', 'gain[att]', 'tau']
    out = section_overlay(space, {'gain[pos]': 2.0, 'gain[att]': 3.0, 'tau': 0.5},
                          {'gain': [1.0] * 6, 'tau': 0.1})
    assert out == {'gain': [2.0, 2.0, 2.0, 3.0, 3.0, 3.0], 'tau': 0.5}
    # element by element without groups
    assert [d.name for d in dimensions([SearchParam('v', 0, 1, shape=2)])] == ['v[0]', 'v[1]']
    # a setting with differing elements in a group is not a point
    assert defaults_point(space, {'gain': [1, 1, 2, 3, 3, 3], 'tau': 0.1}) is None
    assert defaults_point(space, {'gain': [1] * 6, 'tau': 5.0}) is None     # out of range


@pytest.mark.parametrize('param, words', [
    (SearchParam('a', 1.0, 1.0), 'low < high'),
    (SearchParam('a', 0.0, 1.0, log=True), 'log range must be positive'),
    (SearchParam('a', 0.1, 1.0, groups={'x': (0,)}), 'groups need a vector shape'),
    (SearchParam('a', 0.1, 1.0, shape=3, groups={'x': (0, 1)}), 'cover the elements 0..2'),
    (SearchParam('a', float('nan'), 1.0), 'finite'),
    ('a', 'must be SearchParam'),
])
def test_bad_spaces_are_refused_with_the_reason(param, words):
    with pytest.raises(SearchSpaceError, match=words):
        dimensions([param])


def test_a_class_without_a_space_is_refused_clearly():
    class Bare:
        pass
    with pytest.raises(SearchSpaceError, match='declares no search_space'):
        search_space_of(Bare)


def test_every_built_in_vector_gain_is_searched_per_physical_channel_group():
    """Poles and gains go their own way on x-y, z, phi-theta and psi (issue 24): z (thrust,
    mass error) and psi (own inertia, no gust) are never tied to another channel."""
    from quad_observers.ekf import ExtendedKalmanFilter
    from quad_observers.nn_observer import MLNNObserver, SHLNNObserver
    from quad_observers.search import CHANNEL_GROUPS
    from quad_observers.smo import SlidingModeObserver
    assert CHANNEL_GROUPS == {'xy': (0, 1), 'z': (2,), 'phi_theta': (3, 4), 'psi': (5,)}
    vector_keys = {SlidingModeObserver: {'l1', 'l2', 'k1', 'k2'},
                   MLNNObserver: {'observer_poles'}, SHLNNObserver: {'observer_poles'},
                   ExtendedKalmanFilter: {'process_noise_accel'}}
    for cls, keys in vector_keys.items():
        grouped = {p.key: p.groups for p in search_space_of(cls) if p.key in keys}
        assert grouped == {k: CHANNEL_GROUPS for k in keys}, cls
        names = [d.name for d in dimensions(search_space_of(cls))]
        for key in keys:
            assert [n for n in names if n.startswith(key + '[')] == \
                [f'{key}[{g}]' for g in CHANNEL_GROUPS]
