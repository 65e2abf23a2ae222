"""The disturbance sweep's report (`quad study --wind-gains`, evaluate/disturbance.py): the
markdown of disturbance.md (per gain Table 4 beside the paper's, the ordering, the implied
gains) and the figure disturbance.png. Reads disturbance.json's document only."""
from __future__ import annotations

from ..config import ConfigError
from .disturbance import (PAPER_ORDER, gain_text, group_name, mean_curve, parse_gains,
                          run_disturbance)
from .summary import MEASUREMENT, STATES
from .tuned_study import SUFFIX, comparison_table, observers_of, setting

def _e(value) -> str:
    return '–' if value is None else f'{value:.2e}'


def _mse_tables(summary: dict, tuned: dict, cases) -> list[str]:
    from .study import PAPER_TABLE_4
    lines = []
    for case in cases:
        mse = summary.get('mse', {}).get(case)
        if not mse:
            continue
        entry = next(iter(summary['flights'][case].values()))
        outcomes = ', '.join(f'{k} {v}' for k, v in sorted(entry['outcomes'].items()) if v)
        lines += [f'#### Case {case}: mean MSE over {entry["n"]} seeds ({outcomes}); '
                  'paper Table 4 beside', '',
                  '| observer | ' + ' | '.join(STATES) + ' |', '|---|' + '---|' * len(STATES)]
        for name in observers_of(tuned):
            for ours in [name] + ([f'{name}{SUFFIX}'] if name in tuned else []):
                row = mse.get(ours) or {}
                lines.append(f'| {ours} | ' + ' | '.join(
                    _e((row.get(s) or {}).get('mean')) for s in STATES) + ' |')
            paper = PAPER_TABLE_4.get(name, {}).get(case)
            if paper:
                lines.append(f'| *paper {name}* | ' + ' | '.join(
                    f'*{v:.2e}*' for v in paper) + ' |')
        row = mse.get(MEASUREMENT) or {}
        lines.append(f'| {MEASUREMENT} | ' + ' | '.join(
            _e((row.get(s) or {}).get('mean')) for s in STATES) + ' |')
        lines.append('')
    return lines


def _ordering_table(rows: list[dict], gains, cases, tuned) -> list[str]:
    names = [setting(n, tuned) for n in PAPER_ORDER]
    lines = [f'## The paper\'s ordering {" < ".join(names)}, per gain', '',
             'States (of 6) where it holds in the mean MSEs; in brackets, where both steps '
             f'({names[0]} vs {names[1]}, {names[1]} vs {names[2]}) are also significantly '
             'lower (the gain\'s Holm family). Which states: the lists below the table.', '',
             '| wind gain (1/s) | ' + ' | '.join(f'case {c}' for c in cases) + ' |',
             '|---|' + '---|' * len(cases)]
    listed = []
    for gain in gains:
        cells = []
        for case in cases:
            mine = [r for r in rows if r['gain'] == gain and r['case'] == case]
            held = [r['state'] for r in mine if r['in_means']]
            sig = [r['state'] for r in mine if r['significant']]
            cells.append(f'{len(held)} ({len(sig)})' if mine else '–')
            if held:
                listed.append(f'- gain {gain_text(gain)}, case {case}: holds in the means on '
                              f'{", ".join(held)}' + (f'; significantly on {", ".join(sig)}'
                                                       if sig else ''))
        lines.append(f'| {gain_text(gain)} | ' + ' | '.join(cells) + ' |')
    return lines + [''] + (listed or ['- it holds at no gain, case and state in the means']) + ['']


def _implied_table(rows: list[dict], cases) -> list[str]:
    lines = ['## The gain the paper\'s numbers imply', '',
             'Per observer (at its tuned setting and at its default), case and state: the gain '
             '(1/s) at which our mean MSE equals the paper\'s Table 4 value, ln(mean MSE) '
             'interpolated linearly against ln(gain) between the two swept positive gains that '
             'bracket it (`implied_gain`). `< floor`: the paper\'s value is below our MSE at '
             'gain 0 (no gust, noise only); `> G`: above our MSE at the largest gain swept G; '
             '`0–G`: between our MSE at gain 0 and at the smallest positive gain G; "also": '
             'the curve is not monotone and crosses the value again.', '',
             '| observer | case | ' + ' | '.join(STATES) + ' |',
             '|---|---|' + '---|' * len(STATES)]
    keyed = {(r['observer'], r['case'], r['state']): r for r in rows}
    for observer in dict.fromkeys(r['observer'] for r in rows):
        for case in cases:
            if not any((observer, case, s) in keyed for s in STATES):
                continue
            lines.append(f'| {observer} | {case} | ' + ' | '.join(
                keyed[(observer, case, s)]['text'] if (observer, case, s) in keyed else '–'
                for s in STATES) + ' |')
    return lines + ['']


def _header(doc: dict) -> list[str]:
    tuned = doc['tuned']
    lines = ['# Disturbance sweep: Table 4 of the tuned observers at each gust gain', '']
    if doc.get('command'):
        lines += [f'`{doc["command"]}`', '']
    files = []
    for name, entry in tuned.items():
        for case, item in entry['cases'].items():
            where = '' if case == '*' else f' (case {case})'
            files.append(f'{name}{where}: `{item["file"]}`'
                         + (f' — {item["note"]}' if item.get('note') else ''))
    lines += [f'- wind gains `plant.wind.gain` (k_w, 1/s): '
              f'{", ".join(gain_text(g) for g in doc["gains"])}; cases '
              f'{", ".join(doc["cases"])}; seeds {seed_span(doc["seeds"])} '
              f'({len(doc["seeds"])}); {doc["duration_s"]:g} s flights',
              f'- {doc["flight_count"]} open-loop flights (the default EKF feeds the '
              f'controller), {len(doc["failures"])} failed; wall time '
              f'{doc["wall_s"]:.0f} s (flying {doc["throughput"]["wall_s"]:.0f} s)',
              '- tuned overlays: ' + '; '.join(files),
              *[f'- retrained for the sweep: {r["observer"]} (case {r["case"]}) at '
                f'{", ".join(r["moved"])} -> `{r["weights"]}`' for r in doc.get('retrained') or ()],
              '- every observer at its default and each tuned one as `<name>_tuned` in the same '
              'flight; flights of one case and seed share their noise and gust draws across '
              'gains (the gain scales the gust acceleration). Units m², rad².', '']
    for failure in doc['failures']:
        lines.append(f'- failed: {failure["name"]}: {failure["error"]}')
    return lines


def seed_span(seeds) -> str:
    seeds = list(seeds)
    if seeds and seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 1:
        return f'{seeds[0]}-{seeds[-1]}'
    return ','.join(map(str, seeds))


def markdown(doc: dict) -> str:
    tuned, gains, cases = doc['tuned'], doc['gains'], doc['cases']
    lines = _header(doc)
    lines += ['## Table 4 per gain', '',
              'Mean MSE over seeds; the paper\'s row (italics) below each observer of its '
              'Table 4. Every flight counts whatever its outcome (summary.summarise).', '']
    for gain in gains:
        lines += [f'### Wind gain {gain_text(gain)} 1/s', '']
        lines += _mse_tables(doc['summary'].get(group_name(gain), {}), tuned, cases)
    lines += _ordering_table(doc['ordering'], gains, cases, tuned)
    lines += ['## Paired comparisons of the paper\'s ordering, per gain', '']
    for gain in gains:
        result = doc['comparisons'].get(gain_text(gain))
        if result and result['comparisons']:
            lines += comparison_table(result, f'Wind gain {gain_text(gain)} 1/s: between '
                                               'observers at their tuned settings')
    lines += _implied_table(doc['implied_gains'], cases)
    lines += ['![mean MSE against the wind gain, case A](disturbance.png)', '']
    return '\n'.join(lines) + '\n'


def figure(doc: dict, path) -> None:
    """OUT/disturbance.png: per state, case A's mean MSE against the gain for each tuned
    observer (log-log; gain 0 drawn as a square a decade below the smallest positive gain,
    its tick labelled 0, past a shaded break in the axis, joined to the rest by a dotted
    line), the measurement's beside in grey, and the paper's
    case-A values as horizontal dashed lines in the observer's colour."""
    from matplotlib.figure import Figure

    from .study import PAPER_TABLE_4
    tuned, gains = doc['tuned'], sorted(doc['gains'])
    positive = [g for g in gains if g > 0]
    zero_at = (min(positive) / 10.0) if positive else 1.0
    where = {g: (g if g > 0 else zero_at) for g in gains}
    fig = Figure(figsize=(13.0, 7.6), dpi=110)
    fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.15, wspace=0.28, hspace=0.38)
    axes = fig.subplots(2, 3).ravel()
    colours = {}
    palette = ['C0', 'C1', 'C2', 'C3', 'C4', 'C5', 'C6', 'C8', 'C9']
    names = [f'{n}{SUFFIX}' for n in observers_of(tuned) if n in tuned]
    for i, name in enumerate(names):
        colours[name[:-len(SUFFIX)]] = palette[i % len(palette)]
    for ax, state in zip(axes, STATES):
        for name in names + [MEASUREMENT]:
            curve = mean_curve(doc['summary'], gains, 'A', name, state)
            if not curve:
                continue
            xs = [g for g in sorted(curve) if g > 0]
            colour = '0.55' if name == MEASUREMENT else colours[name[:-len(SUFFIX)]]
            style = (dict(lw=1.0, ls=':', marker='.') if name == MEASUREMENT
                     else dict(lw=1.6, marker='o', ms=4))
            ax.plot([where[g] for g in xs], [curve[g] for g in xs], color=colour, label=name,
                    **style)
            if 0.0 in curve:                # gain 0: a square, joined across the break by dots
                ends = [0.0] + xs[:1]
                ax.plot([where[g] for g in ends], [curve[g] for g in ends], color=colour,
                        lw=0.9, ls=':')
                ax.plot([zero_at], [curve[0.0]], color=colour, marker='s', ms=4, ls='none')
        for base, row in PAPER_TABLE_4.items():
            if 'A' in row:
                ax.axhline(row['A'][STATES.index(state)], ls='--', lw=1.1,
                           color=colours.get(base, '0.3'), label=f'paper {base}')
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.set_xticks([where[g] for g in gains])
        ax.set_xticklabels([gain_text(g) for g in gains])
        ax.minorticks_off()
        if 0.0 in gains and positive:
            ax.axvspan(zero_at * 1.6, min(positive) / 1.6, color='0.92', zorder=0)
        unit = 'rad²' if state in ('phi', 'theta', 'psi') else 'm²'
        ax.set_title(f'{state}', fontsize=10)
        ax.set_ylabel(f'mean MSE ({unit})', fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(True, which='major', alpha=0.3)
    for ax in axes[3:]:
        ax.set_xlabel('wind gain k_w (1/s); shaded: axis break, square: gain 0',
                      fontsize=9)
    from .plot import unique_legend
    handles, labels = unique_legend(axes)
    fig.legend(handles, labels, loc='lower center', ncol=min(len(labels), 8), fontsize=8,
               frameon=False)
    n = len(doc['seeds'])
    fig.suptitle(f'Case A, open loop (EKF feeding): mean MSE over {n} seed(s) of '
                 f'{doc["duration_s"]:g} s flights against the gust gain, tuned observers; '
                 "dashed: the paper's Table 4", fontsize=11)
    fig.savefig(path)


def write_report(doc: dict, out) -> None:
    """OUT/disturbance.png (`figure`) and OUT/disturbance.md (`markdown`)."""
    from pathlib import Path
    out = Path(out)
    figure(doc, out / 'disturbance.png')
    (out / 'disturbance.md').write_text(markdown(doc))


def command_text(args, gains, seeds) -> str:
    """The command line that reproduces a run (disturbance.md's first line)."""
    import shlex
    parts = ['ros2_ws/run', 'quad', 'study', '--tuned', *map(str, args.tuned),
             '--wind-gains', ','.join(gain_text(g) for g in gains),
             '--seeds', seed_span(seeds), '--duration', f'{args.duration:g}',
             '--out', str(args.out)]
    parts += ['--scheduler', args.scheduler] if args.scheduler else ['--workers',
                                                                      str(args.workers)]
    return shlex.join(parts)


def run_cli(args) -> int:
    """`quad study --tuned FILE... --wind-gains G,...` (cli/study.py): flies the sweep, prints
    disturbance.md; exit 1 if a flight failed. ConfigError (exit 2) for bad --wind-gains,
    no --tuned, or --bag."""
    from .sweep import parse_seeds, report_failures
    from .tuned_study import TUNED_SEEDS
    gains = parse_gains(args.wind_gains)
    if not args.tuned:
        raise ConfigError('--wind-gains needs --tuned FILE... (the sweep is of the tuned '
                          'observers beside their defaults)')
    if args.bag:
        raise ConfigError('--wind-gains flights are scored without bags (--bag is for the '
                          'standard study)')
    seeds = parse_seeds(args.seeds or TUNED_SEEDS)
    doc = run_disturbance(args.tuned, gains, seeds, args.duration, args.out, args.workers,
                          scheduler=args.scheduler, show_progress=not args.quiet,
                          command=command_text(args, gains, seeds))
    write_report(doc, args.out)
    print(markdown(doc))
    return report_failures('quad study --wind-gains', doc, args.out)
