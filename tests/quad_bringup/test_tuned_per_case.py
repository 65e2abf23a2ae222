"""`quad study --tuned [CASE:]FILE` (docs/tuning.md): one overlay per observer and case, a plain
FILE for every case without its own; a weights file an overlay names relative to itself is
found beside it wherever the command runs."""
from __future__ import annotations

import pytest

from quad_bringup.config import ConfigError, resolve, weights_beside
from quad_bringup.evaluate import tuned_study as TS
from quad_bringup.evaluate.study import flight_config


def overlay(folder, name, l1):
    path = folder / name
    path.write_text(f'smo:\n  ros__parameters:\n    l1: [{l1}, {l1}, {l1}, 2.0, 2.0, 2.0]\n')
    return path


def test_each_case_flies_its_own_overlay_and_the_plain_file_the_rest(tmp_path):
    every, only_b = overlay(tmp_path, 'smo.yaml', 11.0), overlay(tmp_path, 'smo-B.yaml', 33.0)
    tuned = TS.load_tuned([str(every), f'B:{only_b}'])
    assert set(tuned['smo']['cases']) == {TS.ALL_CASES, 'B'}
    l1 = {}
    for job in TS.jobs(tuned, [101], 5.0, 'ABC'):
        if job['group'] == 'smo feeding (tuned)':
            l1[job['case']] = flight_config(job)['smo_tuned']['l1'][0]
    assert l1 == {'A': 11.0, 'B': 33.0, 'C': 11.0}


def test_a_case_without_an_overlay_and_two_for_one_case_are_refused(tmp_path):
    a, b = overlay(tmp_path, 'a.yaml', 11.0), overlay(tmp_path, 'b.yaml', 12.0)
    tuned = TS.load_tuned([f'A:{a}'])
    with pytest.raises(ConfigError, match='none for case B'):
        TS.jobs(tuned, [101], 5.0, 'AB')
    with pytest.raises(ConfigError, match='tuned for case A by both'):
        TS.load_tuned([f'A:{a}', f'A:{b}'])
    with pytest.raises(ConfigError, match='tuned for every case by both'):
        TS.load_tuned([a, b])


def test_weights_named_beside_an_overlay_are_found_from_any_folder(tmp_path, monkeypatch):
    folder = tmp_path / 'tuned'
    folder.mkdir()
    sections = {'mlnn': {'weights': 'mlnn.weights.json', 'adapt': True},
                'shlnn': {'weights': 'shipped'}, 'ekf': {'q': 1}}
    out = weights_beside(sections, folder)
    assert out['mlnn'] == {'weights': str(folder / 'mlnn.weights.json'), 'adapt': True}
    assert out['shlnn'] == {'weights': 'shipped'} and out['ekf'] == {'q': 1}
    assert sections['mlnn']['weights'] == 'mlnn.weights.json'       # the input is not changed
    for keyword in ('none', 'zero', 'shipped'):
        assert weights_beside({'m': {'weights': keyword}}, folder)['m']['weights'] == keyword
    # through `quad fly --config FILE`: run from another folder, the file beside the overlay
    (folder / 'mlnn.yaml').write_text('mlnn:\n  ros__parameters:\n    weights: none\n'
                                      'shlnn:\n  ros__parameters:\n    weights: w.json\n')
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=str(folder / 'w.json')):
        resolve(str(folder / 'mlnn.yaml'))


def test_a_folder_of_overlays_gives_each_its_case_by_its_name(tmp_path):
    overlay(tmp_path, 'smo-B.yaml', 33.0)
    overlay(tmp_path, 'smo.yaml', 11.0)
    (tmp_path / 'notes.txt').write_text('not an overlay')
    assert TS.expand_folders([tmp_path]) == [f'B:{tmp_path / "smo-B.yaml"}',
                                             str(tmp_path / 'smo.yaml')]
    assert set(TS.load_tuned([tmp_path])['smo']['cases']) == {'B', TS.ALL_CASES}
