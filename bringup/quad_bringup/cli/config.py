"""`quad config show`: the resolved configuration, as stored in the bag (docs/protocol.md
"Command line")."""
from __future__ import annotations

from ..config import to_parameter_file
from .common import add_config_options, config_from_args


def add_parser(sub) -> None:
    config = sub.add_parser('config', help='configuration tools')
    config_sub = config.add_subparsers(dest='config_command', required=True)
    show = config_sub.add_parser('show', help='the full resolved configuration')
    add_config_options(show)
    show.set_defaults(func=run)


def run(args) -> int:
    """`quad config show`: the configuration in ROS 2 parameter-file format."""
    print(to_parameter_file(config_from_args(args)), end='')
    return 0
