"""Command line of crash_analysis: `python -m crash_analysis <command> ...`."""

import importlib
import sys

from crash_analysis.core.errors import EXIT_BAD_INPUT, EXIT_OK


# command -> (module, function, one-line help). The import is lazy on purpose: a command's module
# loads only when it runs, so `solve` works without ROS and `--help` imports nothing heavy.
COMMANDS = {
    'main': ('crash_analysis.cli.main_job', 'main', 'run the paper crash on a live ROS 2 graph'),
    'solve': ('crash_analysis.cli.solve', 'main', 'solve one impact from a YAML/JSON case'),
    'runout': (
        'crash_analysis.cli.runout',
        'main',
        'move vehicles to rest on their tyres from a YAML/JSON case',
    ),
    'resolve': (
        'crash_analysis.cli.resolve',
        'main',
        're-solve a recorded run with other settings',
    ),
    'reconstruct': (
        'crash_analysis.cli.reconstruct',
        'main',
        'fit the speeds of a crash to its evidence, with their uncertainty',
    ),
    'batch': (
        'crash_analysis.cli.batch',
        'main',
        're-solve many recordings on Ray (batch resolve RUNS... --out DIR)',
    ),
    'view': ('crash_analysis.cli.view', 'main', 'show MCAP runs in Rerun'),
    'recover': ('crash_analysis.cli.recover', 'main', 'repair a killed recording'),
}


def _usage() -> str:
    lines = ['usage: python -m crash_analysis <command> [args]', '', 'commands:']
    lines += [f'  {name:<11} {entry[2]}' for name, entry in COMMANDS.items()]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch to the command named by the first argument; return its exit code."""
    args = sys.argv[1:] if argv is None else argv
    if args and args[0] in ('-h', '--help'):
        print(_usage())
        return EXIT_OK
    if not args or args[0] not in COMMANDS:
        what = f'unknown command {args[0]!r}' if args else 'no command given'
        print(
            f'crash_analysis: error: {what}; the commands are {", ".join(COMMANDS)} '
            '(python -m crash_analysis --help)',
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    module_name, function_name, _ = COMMANDS[args[0]]
    function = getattr(importlib.import_module(module_name), function_name)
    return int(function(args[1:]) or EXIT_OK)


if __name__ == '__main__':
    sys.exit(main())
