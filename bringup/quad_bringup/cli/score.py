"""`quad score`: one bag's score.json, or many bags side by side over seeds
(docs/protocol.md "Command line"); with `--compare A,B`, paired statistics of observers
over the bags' flights instead (docs/statistics.md)."""
from __future__ import annotations

import json
import sys


def add_parser(sub) -> None:
    score = sub.add_parser('score', help='score bags (Table 4 layout)')
    score.add_argument('bags', nargs='+', metavar='BAG')
    score.add_argument('--format', choices=('table', 'json', 'csv'), default='table')
    score.add_argument('--window', help='T0:T1 seconds')
    score.add_argument('--compare', action='append', metavar='A,B',
                       help='paired statistics of observer A against B over the flights '
                            '(paired by case and seed; repeatable; docs/statistics.md)')
    score.set_defaults(func=run)


def run(args) -> int:
    """One bag: its score.json; many: Table 4 side by side with mean/spread over seeds;
    --compare: the paired comparison of observers instead (quad_bringup.api.score and
    compare)."""
    from .. import api
    from ..evaluate.score import format_csv, format_table
    from ..evaluate.summary import format_problem, format_summary_csv, format_summary_table
    if args.compare:
        api.parse_pairs(args.compare)         # a malformed pair is refused before scoring
    scores = api.score(args.bags, window=args.window)
    for problem in scores.problems:
        print(f'quad score: {format_problem(problem)}', file=sys.stderr)
    if args.compare:
        result = api.compare(scores, args.compare)
        if args.format == 'json':
            print(json.dumps(result, indent=1, sort_keys=True))
        elif args.format == 'csv':
            print(result.csv(), end='')
        else:
            print(result.table(), end='')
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
        summary = scores.summary()
        if args.format == 'json':
            print(json.dumps(summary, indent=1, sort_keys=True))
        elif args.format == 'csv':
            print(format_summary_csv(summary), end='')
        else:
            print(format_summary_table(summary))
    return 1 if any(not p['scored'] for p in scores.problems) else 0
