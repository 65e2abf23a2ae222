"""`quad score`: one bag's score.json, or many bags side by side over seeds
(docs/protocol.md "Command line")."""
from __future__ import annotations

import json
import sys

from ..config import ConfigError


def add_parser(sub) -> None:
    score = sub.add_parser('score', help='score bags (Table 4 layout)')
    score.add_argument('bags', nargs='+', metavar='BAG')
    score.add_argument('--format', choices=('table', 'json', 'csv'), default='table')
    score.add_argument('--window', help='T0:T1 seconds')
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


def run(args) -> int:
    """One bag: its score.json; many: Table 4 side by side with mean/spread over seeds."""
    from ..evaluate.score import format_csv, format_table
    from ..evaluate.summary import (format_problem, format_summary_csv, format_summary_table,
                          score_bags, summarise)
    scores, problems = score_bags(args.bags, _parse_window(args.window))
    for problem in problems:
        print(f'quad score: {format_problem(problem)}', file=sys.stderr)
    if len(args.bags) == 1:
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
