"""The `quad` command (docs/protocol.md "Command line")."""
from __future__ import annotations

import argparse
import importlib
import sys

from ..config import ConfigError
from ..errors import QuadError

# The verbs, in the order `quad --help` lists them: each is the module cli/<verb>.py, with
# add_parser(sub) (its subcommand, set_defaults(func=run)) and run(args) -> exit code.
VERBS = ('fly', 'score', 'config', 'plot', 'replay', 'switch', 'set', 'observer', 'fault',
         'sweep', 'study', 'tune', 'train', 'bench')


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='quad', description=__doc__)
    sub = parser.add_subparsers(dest='command', required=True)
    for verb in VERBS:
        importlib.import_module(f'{__name__}.{verb}').add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f'quad: configuration error: {exc}', file=sys.stderr)
        return 2
    except (QuadError, FileExistsError) as exc:     # (the API's errors: docs/api.md "Errors")
        print(f'quad: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
