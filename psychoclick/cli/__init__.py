"""The ``psychoclick`` command line: :mod:`psychoclick.cli.main` holds the command table.

Each command is one module ``psychoclick.cli.<name>`` with this contract::

    HELP = "one line shown by psychoclick --help"
    EXAMPLES = "examples:\\n  psychoclick NAME ...\\n"   # the epilog of NAME --help
    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int: ...

At module level a command module imports only the standard library and
:mod:`psychoclick.errors` (and the shared argument types of
:mod:`psychoclick.cli.arguments`); numpy, pandas, scipy, numba, rerun, matplotlib, pydantic, yaml and
psychoclick's simulation modules are imported inside ``run``, so that ``--help`` is instant.
Every option's help gives its unit and default.
"""
