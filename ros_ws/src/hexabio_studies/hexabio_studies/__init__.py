"""hexabio_studies: the thesis's tables and figures, run on the simulated rig.

Each study is a ``hexabio`` subcommand (``commands.COMMANDS``, registered through the
``hexabio.commands`` entry point) that runs trials through hexabio_bringup's runners.
"""
