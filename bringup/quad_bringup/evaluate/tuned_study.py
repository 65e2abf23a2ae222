"""`quad study --tuned FILE...`: the Table 4 comparison with every observer at its tuned
setting and at its default, side by side, on held-out seeds, with paired statistics
(docs/tuning.md "The study on tuned observers", docs/statistics.md).

    ros2_ws/run quad study --tuned tuned/smo.yaml tuned/mlnn.yaml ... [--seeds 101-120]
        [--duration 100] [--out study-tuned] [--workers 2 | --scheduler ADDRESS]

Each FILE is a `quad tune` overlay (one observer's section). Per case A, B, C and seed:
- one open-loop flight: the default EKF feeds the controller, beside it every observer at
  its default and each tuned one as a second instance `<name>_tuned`, so both settings see
  the very same flight (paired within the flight);
- for each observer, one flight with it feeding the controller at its default, and one
  with its tuned instance feeding (paired by case and seed: the same noise and gust draws).
Statistics (evaluate/paired.py): log MSE per state and case, tuned against default (one
Holm family) and between the observers at their tuned settings (another); tracking: the 3D
tracking RMSE of each feeding, a flight that did not complete counting
tune.DIVERGED_RMSE_M (the tuning's rule), tuned against default and between observers.
"""
from __future__ import annotations

import copy
import itertools
import json
from pathlib import Path

import yaml

from quad_plant.params import CASES

from ..config import ConfigError, weights_beside
from .paired import compare_scores, compare_values, with_holm
from .summary import STATES, summarise
from .tune import DIVERGED_RMSE_M, flight_value

TUNED_SEEDS = '101-120'
SUFFIX = '_tuned'
OPEN_LOOP = 'open loop (EKF feedback)'
BUILTIN = ('mlnn', 'shlnn', 'ekf', 'smo')
#: The paper's claimed ordering, tested pair by pair at the tuned settings (and the EKF).
ORDER_PAIRS = [('mlnn', 'shlnn'), ('shlnn', 'smo'), ('mlnn', 'smo'), ('ekf', 'smo'),
               ('ekf', 'mlnn'), ('ekf', 'shlnn')]


#: The key of an overlay that applies to every case (a FILE given without CASE:).
ALL_CASES = '*'


def split_case(item: str) -> tuple[str, str]:
    """'B:tuned/mlnn-B.yaml' -> ('B', 'tuned/mlnn-B.yaml'); a plain FILE -> (ALL_CASES, FILE)."""
    head, sep, rest = str(item).partition(':')
    if sep and head in CASES:
        return head, rest
    return ALL_CASES, str(item)


def _read_overlay(file: str) -> tuple[str, str, dict]:
    """(observer name, MODULE:CLASS, ros__parameters) of one `quad tune` overlay file."""
    from quad_observers.registry import BUILTIN as CLASSES
    path = Path(file)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f'--tuned {file}: cannot read it: {exc}') from None
    if not isinstance(doc, dict):
        raise ConfigError(f'--tuned {file}: not a quad tune overlay (a YAML mapping)')
    sections = {k: v for k, v in doc.items() if k != 'run'}
    if len(sections) != 1:
        raise ConfigError(f'--tuned {file}: a quad tune overlay has one observer section, '
                          f'found {sorted(sections)}')
    (name, body), = sections.items()
    params = body.get('ros__parameters') if isinstance(body, dict) else None
    if not isinstance(params, dict):
        raise ConfigError(f'--tuned {file}: section {name!r} has no ros__parameters mapping')
    classes = ((doc.get('run') or {}).get('ros__parameters') or {}).get('observer_classes', {})
    spec = classes.get(name) or CLASSES.get(name)
    if spec is None:
        raise ConfigError(f'--tuned {file}: {name!r} is neither built in nor given a class '
                          '(run.observer_classes)')
    params = weights_beside({name: params}, path.parent)[name]
    if 'weights' in params and 'weights_sha256' not in params:
        params['weights_sha256'] = ''     # its own file, pinned when the flight is configured
    return name, spec, params


def expand_folders(items) -> list[str]:
    """Each folder among the --tuned items becomes its overlays: NAME-CASE.yaml as
    'CASE:path' (CASE one of A, B, C), any other *.yaml as a plain (every-case) file."""
    out = []
    for item in items:
        path = Path(str(item))
        if not path.is_dir():
            out.append(str(item))
            continue
        for file in sorted(path.glob('*.yaml')):
            stem, _, case = file.stem.rpartition('-')
            out.append(f'{case}:{file}' if stem and case in CASES else str(file))
    return out


def load_tuned(files) -> dict:
    """{observer: {'class', 'cases': {CASE or ALL_CASES: {'overlay', 'file'}}}} of `quad tune`
    overlay files, each `FILE` (every case), `CASE:FILE` (that case's, tuned on it with
    `quad tune --cases CASE`) or a folder of them (`expand_folders`); ConfigError for a file
    that is not an overlay (one observer section), two files for one observer and case, or
    one class under two names."""
    tuned: dict = {}
    for item in expand_folders(files):
        case, file = split_case(item)
        name, spec, params = _read_overlay(file)
        entry = tuned.setdefault(name, {'class': spec, 'cases': {}})
        if entry['class'] != spec:
            raise ConfigError(f'--tuned {file}: {name} is {spec} here and {entry["class"]} in '
                              'another file')
        if case in entry['cases']:
            where = 'every case' if case == ALL_CASES else f'case {case}'
            raise ConfigError(f'--tuned: {name} is tuned for {where} by both '
                              f'{entry["cases"][case]["file"]} and {file}')
        entry['cases'][case] = {'overlay': params, 'file': str(file)}
    return tuned


def tuned_overlay(tuned: dict, name: str, case: str) -> dict:
    """The overlay of `name` for `case`: the case's own file, else the every-case one;
    ConfigError if neither was given."""
    cases = tuned[name]['cases']
    chosen = cases.get(case) or cases.get(ALL_CASES)
    if chosen is None:
        raise ConfigError(f'--tuned: {name} has overlays for cases {sorted(cases)} but none '
                          f'for case {case} (give {case}:FILE or a FILE for every case)')
    return chosen['overlay']


def tuned_instances(tuned: dict, case: str) -> dict:
    """{'<name>_tuned': (MODULE:CLASS, name, overlay)} for case `case`: the study.flight_config
    instances of the tuned observers."""
    return {f'{n}{SUFFIX}': (t['class'], n, tuned_overlay(tuned, n, case))
            for n, t in tuned.items()}


def retrain_where_moved(tuned: dict, folder: Path, log=print, small: bool = False) -> list[dict]:
    """Weights for every tuned neural overlay that moves a setting its observer's weights
    depend on (the class's `weights_depend_on`: the poles that shape the training inputs)
    and names no weights file of its own: trained at that setting (`quad train`'s recipe, the
    observer's one variant) into FOLDER/<name>-<case>.json, one training per distinct
    setting, and set in the overlay. `quad tune` already names the weights it retrained; an
    overlay written by hand or with --no-retrain gets them here; one that accepts the
    mismatch (`weights_mismatch: accept`) keeps its weights. Returns what was trained
    (`small`: the quick recipe, for tests)."""
    from quad_observers.registry import load_class, observer_config
    from ..config import resolve
    from ..engine.train import train_at_setting
    base = resolve(None, pin_weights=False)
    done: dict = {}
    trained = []
    for name, entry in tuned.items():
        cls = load_class(entry['class'])
        if not hasattr(cls, 'weights_differences'):
            continue
        for case, chosen in entry['cases'].items():
            overlay = chosen['overlay']
            cfg = copy.deepcopy(base)
            cfg[name] = dict(cfg.get(name, {}), **copy.deepcopy(overlay))
            moved = cls.weights_differences(observer_config(cfg, name))
            if not moved or 'weights' in overlay or overlay.get('weights_mismatch') == 'accept':
                continue
            section = cfg[name]
            key = json.dumps([cls.kind] + [section.get(k) for k in cls.weights_depend_on],
                             sort_keys=True)
            if key not in done:
                path = folder / f'{name}-{"all" if case == ALL_CASES else case}.json'
                log(f'quad study --tuned: retraining {name} ({"; ".join(moved)}) -> {path}')
                sha = train_at_setting(base, cls.kind, section, path, log=lambda text: None,
                                       small=small)
                done[key] = {'observer': name, 'case': case, 'moved': moved,
                             'weights': str(path.resolve()), 'sha256': sha}
                trained.append(done[key])
            overlay.update(weights=done[key]['weights'], weights_sha256='')
    return trained


def feeding_group(name: str, tuned: bool) -> str:
    return f'{name} feeding ({"tuned" if tuned else "default"})'


def observers_of(tuned: dict) -> list[str]:
    return list(BUILTIN) + [n for n in tuned if n not in BUILTIN]


def jobs(tuned: dict, seeds, duration_s, cases=CASES) -> list[dict]:
    """The study's flights (module docstring), as evaluate.study.flight_config jobs."""
    names = observers_of(tuned)
    user = [f'run.observer_classes.{n}={tuned[n]["class"]}' for n in names if n not in BUILTIN]
    out = []
    for case in cases:
        instances = tuned_instances(tuned, case)
        for seed in seeds:
            common = dict(case=case, seed=seed, duration_s=duration_s)
            out.append(dict(common, group=OPEN_LOOP, instances=instances,
                            sets=user + [f'run.observers=[{",".join(names)}]',
                                         'controller.feedback=ekf']))
            for name in names:
                sets = user + [f'run.observers=[{name}]', f'controller.feedback={name}']
                out.append(dict(common, group=feeding_group(name, False), sets=sets))
                if name in tuned:
                    twin = f'{name}{SUFFIX}'
                    out.append(dict(common, group=feeding_group(name, True), sets=sets,
                                    instances={twin: instances[twin]}, observers=[twin],
                                    feedback=twin))
    return out


def tracking_value(score: dict) -> float:
    """The 3D tracking RMSE (m) of a flight, the closed-loop tuning's value (a flight that did
    not complete counts DIVERGED_RMSE_M)."""
    return flight_value(score, '', closed_loop=True)


def _tracking_rows(by_group: dict, pairs) -> list[dict]:
    rows = []
    for (group_a, label_a), (group_b, label_b) in pairs:
        for case in CASES:
            a = {s['seed']: tracking_value(s) for s in by_group.get(group_a, [])
                 if s['case'] == case}
            b = {s['seed']: tracking_value(s) for s in by_group.get(group_b, [])
                 if s['case'] == case}
            if len(set(a) & set(b)) < 2:
                continue
            row = compare_values(a, b)
            row.update(case=case, state='tracking 3D', a=label_a, b=label_b)
            row['outcomes_a'] = _outcome_counts(by_group[group_a], case)
            row['outcomes_b'] = _outcome_counts(by_group[group_b], case)
            rows.append(row)
    return with_holm(rows)


def _outcome_counts(scores, case) -> dict:
    counts: dict = {}
    for s in scores:
        if s['case'] == case:
            counts[s['outcome']] = counts.get(s['outcome'], 0) + 1
    return counts


def setting(name: str, tuned: dict) -> str:
    """The observer's name at its tuned setting in the open-loop flights (default if untuned)."""
    return f'{name}{SUFFIX}' if name in tuned else name


def analyse(scores: list[dict], tuned: dict) -> dict:
    """Paired comparisons of the study's flights (each score carries its 'job')."""
    by_group: dict = {}
    for score in scores:
        by_group.setdefault(score['job']['group'], []).append(score)
    open_loop = by_group.get(OPEN_LOOP, [])
    names = observers_of(tuned)
    ordered = [(a, b) for a, b in ORDER_PAIRS if a in names and b in names]
    result = {
        'tuned_vs_default': compare_scores(open_loop, [(f'{n}{SUFFIX}', n) for n in tuned]),
        'between_observers_tuned': compare_scores(
            open_loop, [(setting(a, tuned), setting(b, tuned)) for a, b in ordered]),
        'between_observers_default': compare_scores(open_loop, ordered),
        'tracking_tuned_vs_default': _tracking_rows(
            by_group, [((feeding_group(n, True), f'{n}{SUFFIX}'), (feeding_group(n, False), n))
                       for n in tuned]),
        'tracking_between_observers_tuned': _tracking_rows(
            by_group, [((feeding_group(a, a in tuned), setting(a, tuned)),
                        (feeding_group(b, b in tuned), setting(b, tuned)))
                       for a, b in itertools.combinations(names, 2)]),
    }
    return result


def _cell(row: dict) -> str:
    if row.get('ci_low') is None:
        return f"{row['mean_diff']:+.2f}"
    p = row.get('p_holm')
    star = ' *' if row.get('significant') else ''
    return (f"{row['mean_diff']:+.2f} [{row['ci_low']:+.2f}, {row['ci_high']:+.2f}] "
            f"{row['wins_a']}/{row['n']}" + (f' p={p:.2g}' if p is not None else '') + star)


def comparison_table(result: dict, title: str) -> list[str]:
    rows = result['comparisons'] if isinstance(result, dict) else result
    pairs = list(dict.fromkeys((r['a'], r['b']) for r in rows))
    lines = [f'### {title}', '',
             'Mean paired difference of ln MSE (a − b; negative: a better), 95 % CI, wins of a '
             'out of n, Holm-corrected Wilcoxon p (* at 5 %).', '']
    for case in CASES:
        case_rows = {(r['a'], r['b'], r['state']): r for r in rows if r['case'] == case}
        if not case_rows:
            continue
        lines += [f'Case {case}:', '', '| a vs b | ' + ' | '.join(STATES) + ' |',
                  '|---|' + '---|' * len(STATES)]
        for a, b in pairs:
            cells = [_cell(case_rows[(a, b, s)]) if (a, b, s) in case_rows else '–'
                     for s in STATES]
            lines.append(f'| {a} vs {b} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    return lines


def _tracking_table(rows: list[dict], title: str) -> list[str]:
    lines = [f'### {title}', '',
             'Mean paired difference of ln tracking RMSE 3D (a − b), 95 % CI, wins of a, Holm '
             f'p; a flight that did not complete counts {DIVERGED_RMSE_M:g} m. Outcomes '
             '(completed/diverged/aborted) of a and b beside.', '',
             '| case | a vs b | difference | ratio (geometric mean) | outcomes a | outcomes b |',
             '|---|---|---|---|---|---|']
    for row in rows:
        ratio = f"{row['ratio']:.3g}" if row.get('ratio') else '–'
        fmt = lambda c: ', '.join(f'{k} {v}' for k, v in sorted(c.items()))  # noqa: E731
        lines.append(f"| {row['case']} | {row['a']} vs {row['b']} | {_cell(row)} | {ratio} | "
                     f"{fmt(row['outcomes_a'])} | {fmt(row['outcomes_b'])} |")
    return lines + ['']


def mse_table(summary: dict, names: list[str]) -> list[str]:
    lines = []
    for case in summary.get('cases', []):
        mse = summary['mse'].get(case, {})
        lines += [f'### Case {case}: MSE, mean ± sample spread over '
                  f'{_n(summary, case)} seeds, EKF (default) feeding', '',
                  '| observer | ' + ' | '.join(STATES) + ' |', '|---|' + '---|' * len(STATES)]
        for name in names + ['measurement']:
            row = mse.get(name)
            if not row:
                continue
            lines.append(f'| {name} | ' + ' | '.join(
                f"{row[s]['mean']:.2e} ± {row[s]['sd']:.1e}" if row.get(s) and row[s]['sd']
                is not None else (f"{row[s]['mean']:.2e}" if row.get(s) else '–')
                for s in STATES) + ' |')
        lines.append('')
    return lines


def _n(summary: dict, case: str) -> int:
    (entry,) = summary['flights'][case].values()
    return entry['n']


def markdown(study: dict) -> str:
    tuned = study['tuned']
    names = []
    for n in observers_of(tuned):
        names += [n] + ([f'{n}{SUFFIX}'] if n in tuned else [])
    analysis = study['analysis']
    lines = mse_table(study['summary'].get(OPEN_LOOP, {}), names)
    lines += comparison_table(analysis['tuned_vs_default'],
                               'Open loop: each observer tuned against its default')
    lines += comparison_table(analysis['between_observers_tuned'],
                               'Open loop: between observers, each at its tuned setting')
    lines += comparison_table(analysis['between_observers_default'],
                               'Open loop: between observers, at their defaults')
    lines += _tracking_table(analysis['tracking_tuned_vs_default'],
                             'Feeding the controller: tuned against default')
    lines += _tracking_table(analysis['tracking_between_observers_tuned'],
                             'Feeding the controller: between observers at their tuned settings')
    return '\n'.join(lines) + '\n'


def run_tuned_study(files, seeds, duration_s, out, workers: int, scheduler=None,
                    show_progress: bool = True, cases=CASES) -> dict:
    """Flies the tuned study (`jobs`) on the sweep's engine (bagless), writes
    OUT/flights/<name>/, OUT/study.json and OUT/study.md; returns study.json's content."""
    from .study import fly_jobs
    tuned = load_tuned(files)
    if not tuned:
        raise ConfigError('--tuned needs at least one quad tune overlay file')
    out = Path(out)
    retrained = retrain_where_moved(tuned, out / 'weights')
    sweep, scores, _ = fly_jobs(jobs(tuned, seeds, duration_s, cases), out, scheduler, workers,
                                show_progress, 'quad study --tuned')
    groups: dict = {}
    for score in scores:
        groups.setdefault(score['job']['group'], []).append(score)
    summaries = {group: summarise(group_scores) for group, group_scores in groups.items()}
    study = {'tuned': tuned, 'retrained': retrained, 'seeds': list(seeds), 'duration_s': duration_s,
             'flights': scores, 'summary': summaries, 'failures': sweep['failures'],
             'throughput': {'wall_s': sweep['wall_s'], 'sim_s': sweep['sim_s']}}
    study['analysis'] = analyse(scores, tuned)
    (out / 'study.json').write_text(json.dumps(study, indent=1, sort_keys=True) + '\n')
    (out / 'study.md').write_text(markdown(study))
    return study
