"""The ``hexabio`` command: one entry point to the rig's tools.

Every subcommand names a ``module:function`` that takes the remaining arguments (a list of
str) and returns an exit code or None. The module is imported only when its subcommand runs,
so ``hexabio --help`` stays fast and lists subcommands whose package is not there yet. To add
a subcommand, add one line to SUBCOMMANDS; a package above this one (hexabio_studies) adds
its own table through the ``hexabio.commands`` entry point instead, so nothing here names it.
"""

import argparse
import importlib
from importlib.metadata import entry_points
import sys

SUBCOMMANDS = {
    'bench': ('hexabio_kinematics.bench:main', 'benchmark the kinematics kernels'),
    'graph': ('hexabio_bringup.graph:main', 'run the rig graph (processes or composed)'),
    'topic': ('hexabio_bringup.topic_tool:main', 'list topics, echo one, measure its rate'),
    'bag': ('hexabio_bringup.record.bag_tool:main',
            'look into a bag; recover one whose recorder was killed'),
    'trial': ('hexabio_bringup.trial:main', 'run a protocol, record the bag, write the report'),
    'load-trial': ('hexabio_bringup.load_trials:main',
                   'a joint load test (unconstrained, load control) on a spine specimen'),
    'console': ('hexabio_bringup.nodes.console_node:main',
                "the operator's web console: run and watch trials in a browser"),
    'foxglove': ('hexabio_bringup.nodes.foxglove_bridge_node:hexabio_main',
                 'serve the rig\'s topics and /tf to the Foxglove app (ws://localhost:8765)'),
}


def dispatcher(prog: str, description: str, table: dict, metavar: str = 'COMMAND',
               item: str = 'command'):
    """A parser whose first argument picks one entry of table ({name: ('module:function',
    help)}); the entry's function gets the remaining arguments (see dispatch)."""
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog=f'Run "{prog} {metavar} --help" for the options of a {item}.')
    commands = parser.add_subparsers(dest='command', required=True, metavar=metavar)
    for name, (target, help_text) in table.items():
        # add_help=False: -h/--help and every other option go to the subcommand itself.
        commands.add_parser(name, help=help_text, add_help=False).set_defaults(target=target)
    return parser


def dispatch(parser, argv, prefix: str = '') -> int:
    """Run the entry argv names with the rest of argv; its exit code (None: 0)."""
    args, rest = parser.parse_known_args(argv)
    status = load(f'{prefix}{args.command}', args.target)(rest)
    return 0 if status is None else status


def commands() -> dict:
    """SUBCOMMANDS and every installed package's table of the ``hexabio.commands`` group."""
    table = dict(SUBCOMMANDS)
    for point in sorted(entry_points(group='hexabio.commands'), key=lambda p: p.name):
        table.update(point.load())
    return table


def build_parser():
    return dispatcher('hexabio', 'Tools of the hexabio Gough-Stewart test rig.', commands())


def load(command, target):
    module_name, function_name = target.split(':')
    try:
        return getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as error:
        print(f'hexabio {command}: not available ({target} cannot be loaded: {error})',
              file=sys.stderr)
        sys.exit(2)


def main(argv=None):
    return dispatch(build_parser(), argv)


if __name__ == '__main__':
    sys.exit(main())
