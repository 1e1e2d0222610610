"""Entry point of the ``farm-stereo`` command.

Each subcommand lives in its own module of this package, which provides
``register(subparsers)``: it adds its parser and sets ``func`` to a callable taking the parsed
arguments and returning the exit code. Modules import their heavy dependencies inside ``func``,
so that ``farm-stereo --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ['build_parser', 'main']

SUBCOMMANDS = (
    'pair',
    'synth',
    'eval',
    'bench',
    'bag',
    'demo',
    'calibrate',
    'fleet',
)


def build_parser() -> argparse.ArgumentParser:
    """Build the parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog='farm-stereo', description='Stereo depth for farm roads, without ROS or with bags.')
    subparsers = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    for name in SUBCOMMANDS:
        importlib.import_module(f'farm_stereo_depth.cli.{name}').register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    try:
        # The parser imports every subcommand's module: a Ctrl-C meanwhile is an interrupt too.
        args = build_parser().parse_args(argv)
        return int(args.func(args))
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
