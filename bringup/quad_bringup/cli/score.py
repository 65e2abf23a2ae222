"""`quad score`: one bag's score.json, or many bags side by side over seeds
(docs/protocol.md "Command line"); with `--compare A,B`, paired statistics of observers
over the bags' flights instead (docs/statistics.md)."""
from __future__ import annotations

import json
import sys

from ..config import ConfigError


def add_parser(sub) -> None:
    score = sub.add_parser('score', help='score bags (Table 4 layout)')
    score.add_argument('bags', nargs='+', metavar='BAG')
    score.add_argument('--format', choices=('table', 'json', 'csv'), default='table')
    score.add_argument('--window', help='T0:T1 seconds')
    score.add_argument('--compare', action='append', metavar='A,B',
                       help='paired statistics of observer A against B over the flights '
                            '(paired by case and seed; repeatable; docs/statistics.md)')
    score.set_defaults(func=run)


def _parse_window(text):
    if not text:
        return None
    try:
        a, b = text.split(':')
        window = (float(a), float(b))
    except ValueError:
        raise ConfigError(f'--window expects T0:T1 in seconds, got {text!r}') from None
    if window[1] <= window[0]:
        raise ConfigError(f'--window {text}: T1 must be after T0')
    return window


def _parse_pairs(texts) -> list[tuple[str, str]]:
    """--compare A,B (repeatable) -> [(A, B), ...]; ConfigError for anything else."""
    pairs = []
    for text in texts:
        names = [name.strip() for name in text.split(',')]
        if len(names) != 2 or not all(names):
            raise ConfigError(f'--compare expects two observer names A,B, got {text!r}')
        if names[0] == names[1]:
            raise ConfigError(f'--compare {text}: an observer compared with itself')
        if tuple(names) in pairs:
            raise ConfigError(f'--compare {text} given twice')
        pairs.append(tuple(names))
    return pairs


def _check_names(pairs, scores) -> None:
    """ConfigError for a name that is in no scored bag's MSE rows."""
    known = sorted({name for score in scores for name in score.get('mse') or {}})
    for pair in pairs:
        for name in pair:
            if name not in known:
                raise ConfigError(f'--compare {",".join(pair)}: no scored bag has observer '
                                  f'{name!r} (observers: {", ".join(known) or "none"})')


def _check_paired_counts(pairs, result) -> None:
    """ConfigError for a pair without 2 paired flights in at least one case."""
    for (a, b), left_out in zip(pairs, result['left_out']):
        n = max((row['n'] for row in result['comparisons']
                 if (row['a'], row['b']) == (a, b)), default=0)
        if n < 2:
            raise ConfigError(f'--compare {a},{b}: at most {n} paired flight(s) in a case '
                              f'({left_out["count"]} left out, without both); a '
                              'paired comparison needs 2 or more flights of a case with both')


def _run_compare(args, scores) -> None:
    """--compare: prints the paired comparison (docs/statistics.md) in --format."""
    from ..evaluate.paired import compare_scores, format_compare_csv, format_compare_table
    pairs = _parse_pairs(args.compare)
    _check_names(pairs, scores)
    try:
        result = compare_scores(scores, pairs)
    except ValueError as exc:
        raise ConfigError(f'--compare: {exc}') from None
    _check_paired_counts(pairs, result)
    if args.format == 'json':
        print(json.dumps(result, indent=1, sort_keys=True))
    elif args.format == 'csv':
        print(format_compare_csv(result), end='')
    else:
        print(format_compare_table(result), end='')


def run(args) -> int:
    """One bag: its score.json; many: Table 4 side by side with mean/spread over seeds;
    --compare: the paired comparison of observers instead."""
    from ..evaluate.score import format_csv, format_table
    from ..evaluate.summary import (format_problem, format_summary_csv, format_summary_table,
                          score_bags, summarise)
    if args.compare:
        _parse_pairs(args.compare)            # a malformed pair is refused before scoring
    scores, problems = score_bags(args.bags, _parse_window(args.window))
    for problem in problems:
        print(f'quad score: {format_problem(problem)}', file=sys.stderr)
    if args.compare:
        _run_compare(args, scores)
    elif len(args.bags) == 1:
        for score in scores:
            score.pop('bag', None)
            if args.format == 'json':
                print(json.dumps(score, indent=1, sort_keys=True))
            elif args.format == 'csv':
                print(format_csv(score), end='')
            else:
                print(format_table(score))
    elif scores:
        summary = summarise(scores, problems)
        if args.format == 'json':
            print(json.dumps(summary, indent=1, sort_keys=True))
        elif args.format == 'csv':
            print(format_summary_csv(summary), end='')
        else:
            print(format_summary_table(summary))
    return 1 if any(not p['scored'] for p in problems) else 0
