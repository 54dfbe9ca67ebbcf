"""The solver's parameter table in docs/solver.md, generated from `crash_analysis.core.parameters`.

    python -m crash_analysis.cli.parameter_table [docs/solver.md] [--check]

rewrites the block between BEGIN_MARKER and END_MARKER in that file (run it from the repository
root after changing a ParameterSpec); `--check` only reports whether the block is up to date.
test/test_docs.py fails while the block and `markdown_table()` differ.
"""

import argparse
import math
import pathlib
import sys
from typing import Any

from crash_analysis.core.errors import CommandError, EXIT_FAILED, program, run_command
from crash_analysis.core.parameters import NODE_PARAMETERS, ParameterSpec, VEHICLE_PARAMETERS


COMMAND = 'parameter_table'
DEFAULT_DOC = pathlib.Path('docs') / 'solver.md'
BEGIN_MARKER = (
    '<!-- parameter table: generated from crash_analysis/core/parameters.py by '
    'python -m crash_analysis.cli.parameter_table; do not edit by hand -->'
)
END_MARKER = '<!-- end of the generated parameter table -->'
VEHICLE_PREFIX = 'vehicles.<id>.'


def _ros_type(default: Any) -> str:
    if isinstance(default, bool):
        return 'bool'
    if isinstance(default, int):
        return 'integer'
    if isinstance(default, float):
        return 'double'
    if isinstance(default, list):
        return 'double[]' if default and all(isinstance(v, float) for v in default) else 'string[]'
    return 'string'


def _yaml_value(value: Any) -> str:
    """Return value as a ROS parameter file spells it."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)
    if isinstance(value, list):
        return '[' + ', '.join(_yaml_value(v) for v in value) + ']'
    if value == '':
        return "''"
    return str(value)


def _number(value: float) -> str:
    return f'{value:g}'


def _accepted(spec: ParameterSpec) -> str:
    if spec.choices:
        return r' \| '.join(f'`{choice}`' for choice in spec.choices)
    if spec.minimum is not None and spec.maximum is not None:
        return f'[{_number(spec.minimum)}, {_number(spec.maximum)}]'
    if spec.minimum is not None:
        return f'>= {_number(spec.minimum)}'
    if spec.maximum is not None:
        return f'<= {_number(spec.maximum)}'
    return ''


def _cell(text: str) -> str:
    # A bare '|' would end the cell, '<id>' would be read as an HTML tag, '*' as emphasis.
    return text.replace('|', r'\|').replace('<', '&lt;').replace('*', r'\*')


def _row(name: str, spec: ParameterSpec) -> str:
    cells = (
        f'`{name}`',
        _ros_type(spec.default),
        f'`{_yaml_value(spec.default)}`',
        _accepted(spec),
        'yes' if spec.read_only else '',
        _cell(spec.description),
    )
    return '| ' + ' | '.join(cells) + ' |'


def markdown_table() -> str:
    """Return the Markdown table of every solver parameter, node first, then per vehicle."""
    lines = [
        '| parameter | type | default | accepts | read-only | meaning (unit) |',
        '|---|---|---|---|---|---|',
    ]
    lines += [_row(spec.name, spec) for spec in NODE_PARAMETERS]
    lines += [_row(VEHICLE_PREFIX + spec.name, spec) for spec in VEHICLE_PARAMETERS]
    return '\n'.join(lines) + '\n'


def with_table(text: str, where: str) -> str:
    """Return text with the block between the markers replaced by the current table."""
    begin = text.find(BEGIN_MARKER)
    end = text.find(END_MARKER)
    if begin < 0 or end < begin:
        raise CommandError(
            f'{where} has no block between the markers {BEGIN_MARKER!r} and {END_MARKER!r}'
        )
    head = text[: begin + len(BEGIN_MARKER)]
    return f'{head}\n{markdown_table()}{text[end:]}'


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or with --check, compare) the parameter table of docs/solver.md."""
    parser = argparse.ArgumentParser(prog=program(COMMAND), description=__doc__.splitlines()[0])
    parser.add_argument(
        'doc',
        nargs='?',
        type=pathlib.Path,
        default=DEFAULT_DOC,
        help='the Markdown file holding the markers (default: docs/solver.md)',
    )
    parser.add_argument(
        '--check', action='store_true', help='do not write: exit 1 when the table is out of date'
    )
    options = parser.parse_args(argv)

    def body() -> int:
        path: pathlib.Path = options.doc
        if not path.is_file():
            raise CommandError(
                f'no such file: {path} (run from the repository root or give '
                'the path of docs/solver.md)'
            )
        text = path.read_text()
        new = with_table(text, str(path))
        if new == text:
            print(f'{path}: parameter table up to date')
            return 0
        if options.check:
            print(
                f'{path}: parameter table out of date: run python -m '
                'crash_analysis.cli.parameter_table',
                file=sys.stderr,
            )
            return EXIT_FAILED
        path.write_text(new)
        print(
            f'{path}: parameter table rewritten '
            f'({len(NODE_PARAMETERS)} node and {len(VEHICLE_PARAMETERS)} vehicle parameters)'
        )
        return 0

    return run_command(COMMAND, body)


if __name__ == '__main__':
    sys.exit(main())
