"""``hexabio study NAME ...``: the thesis's applications (ch. 6.3) as studies on the simulated rig.

Each study names a ``module:function`` that takes the remaining arguments and returns an
exit code, imported only when it runs (as the ``hexabio`` command's own subcommands are).
"""

import sys

from hexabio_bringup.cli import dispatch, dispatcher

STUDIES = {
    'bone-graft': ('hexabio_studies.bone_graft:main',
                   'Fig 6.4: stiffness of bone-graft constructs against intact specimens'),
    'disc-cycles': ('hexabio_studies.disc_cycles:main',
                    'Figs 6.5, 6.6: creep of a lumbar disc under repetitive loading'),
    'tibial-tray': ('hexabio_studies.tibial_tray:main',
                    'Fig 6.7: lift-off of a cementless tibial tray under the stance phase of '
                    'gait, with iterative learning control'),
}


def build_parser():
    """The ``hexabio study`` parser: its first argument picks one of STUDIES.

    Returns
    -------
    argparse.ArgumentParser
        hexabio_bringup.cli.dispatcher's parser over STUDIES; every option after NAME goes
        to the study itself.
    """
    return dispatcher('hexabio study', "The thesis's applications of the rig (ch. 6.3).",
                      STUDIES, metavar='NAME', item='study')


def main(argv: list[str] | None = None) -> int:
    """Run the study argv names with the rest of argv (``hexabio study NAME ...``).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``hexabio study`` (default: sys.argv[1:]).

    Returns
    -------
    int
        The study's exit code (0 when it returns None).

    Raises
    ------
    SystemExit
        From argparse on a missing or unknown NAME (and on -h), or with 2 when the study's
        module cannot be loaded.
    """
    return dispatch(build_parser(), argv, prefix='study ')


if __name__ == '__main__':
    sys.exit(main())
