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
    """A parser whose first argument picks one entry of a table of subcommands.

    The entry's function gets the remaining arguments (see dispatch); -h/--help after the
    subcommand goes to it too.

    Parameters
    ----------
    prog : str
        The command's name in usage and help.
    description : str
        Its help's description.
    table : dict of str to tuple of (str, str)
        Subcommand name to ('module:function', help text).
    metavar : str, optional
        The subcommand's name in usage.
    item : str, optional
        What a subcommand is called in the epilog.

    Returns
    -------
    argparse.ArgumentParser
        The parser; its namespace has ``command`` (the name) and ``target`` (the entry's
        'module:function').
    """
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog=f'Run "{prog} {metavar} --help" for the options of a {item}.')
    commands = parser.add_subparsers(dest='command', required=True, metavar=metavar)
    for name, (target, help_text) in table.items():
        # add_help=False: -h/--help and every other option go to the subcommand itself.
        commands.add_parser(name, help=help_text, add_help=False).set_defaults(target=target)
    return parser


def dispatch(parser, argv, prefix: str = '') -> int:
    """Run the entry argv names with the rest of argv.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        A dispatcher's parser.
    argv : list of str or None
        The arguments (None: sys.argv[1:]).
    prefix : str, optional
        Put before the subcommand's name in the message when it cannot be loaded.

    Returns
    -------
    int
        The function's exit code (None: 0).

    Raises
    ------
    SystemExit
        No or an unknown subcommand, --help (argparse), or a function that cannot be
        loaded (load).
    """
    args, rest = parser.parse_known_args(argv)
    status = load(f'{prefix}{args.command}', args.target)(rest)
    return 0 if status is None else status


def commands() -> dict:
    """SUBCOMMANDS and every installed package's table of the ``hexabio.commands`` group.

    Returns
    -------
    dict of str to tuple of (str, str)
        Subcommand name to ('module:function', help text); the entry points' tables, in
        the order of their names, update SUBCOMMANDS.
    """
    table = dict(SUBCOMMANDS)
    for point in sorted(entry_points(group='hexabio.commands'), key=lambda p: p.name):
        table.update(point.load())
    return table


def build_parser():
    """The ``hexabio`` parser: a dispatcher of every subcommand (commands)."""
    return dispatcher('hexabio', 'Tools of the hexabio Gough-Stewart test rig.', commands())


def load(command, target):
    """Import a subcommand's function.

    Parameters
    ----------
    command : str
        The subcommand's name, for the message.
    target : str
        'module:function'.

    Returns
    -------
    callable
        The function.

    Raises
    ------
    SystemExit
        With code 2, after a message on stderr, when the module cannot be imported or has no
        such function.
    """
    module_name, function_name = target.split(':')
    try:
        return getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as error:
        print(f'hexabio {command}: not available ({target} cannot be loaded: {error})',
              file=sys.stderr)
        sys.exit(2)


def main(argv=None):
    """``hexabio``: run the subcommand argv names with the rest of argv.

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default: sys.argv[1:]).

    Returns
    -------
    int
        The subcommand's exit code (None: 0).
    """
    return dispatch(build_parser(), argv)


if __name__ == '__main__':
    sys.exit(main())
