"""The workspace's layout: each package imports only packages below it, and no two modules
import each other (docs/architecture.md, *Layers*).

The import graph is read from the source (every import, module level or in a function; an
``if TYPE_CHECKING:`` block is annotations only and does not count), and the ``hexabio``
command's subcommand tables are checked too: they name modules as strings.
"""
import ast
from pathlib import Path
import subprocess
import sys

import pytest

SRC = Path(__file__).resolve().parents[1] / 'ros_ws' / 'src'

# rank: a package imports only packages of a lower rank (msgs are below everything)
RANKS = {
    'hexabio_core': 0,
    'hexabio_kinematics': 1, 'hexabio_biomech': 1,
    'hexabio_control': 2, 'hexabio_preload': 2, 'hexabio_sim': 2,
    'hexabio_bringup': 3,
    'hexabio_studies': 4,
}


def _modules() -> dict[str, Path]:
    out = {}
    for package in RANKS:
        root = SRC / package
        for path in sorted((root / package).rglob('*.py')):
            parts = path.relative_to(root).with_suffix('').parts
            name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
            out[name] = path
    return out


MODULES = _modules()


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and 'TYPE_CHECKING' in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, child.end_lineno + 1))
    return lines


def _imports(name: str, path: Path) -> set[str]:
    """The workspace modules ``name`` imports (a package's own ``__init__`` for
    ``from package import name`` when name is not a module)."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_lines(tree)
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    out = set()
    for node in ast.walk(tree):
        if getattr(node, 'lineno', None) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parts = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(parts + ([node.module] if node.module else []))
            for a in node.names:
                full = f'{base}.{a.name}'
                out.add(full if full in MODULES else base)
    return {m for m in out if m in MODULES and m != name}


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _package(module: str) -> str:
    return module.split('.')[0]


def test_every_workspace_package_has_a_rank():
    packages = {p.name for p in SRC.iterdir() if p.name.startswith('hexabio_')
                and (p / 'setup.py').exists()}
    assert packages == set(RANKS)


@pytest.mark.parametrize('package', sorted(RANKS))
def test_a_package_imports_only_packages_below_it(package):
    upward = sorted(f'{a} -> {b}' for a, bs in GRAPH.items() if _package(a) == package
                    for b in bs
                    if _package(b) != package and RANKS[_package(b)] >= RANKS[package])
    assert not upward, f'{package} imports packages at or above its rank: {upward}'


def test_no_import_cycles():
    """No module reaches itself through imports (Tarjan's strongly connected components)."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    sys.setrecursionlimit(10_000)
    for v in GRAPH:
        if v not in index:
            visit(v)
    assert not cycles, f'modules that import each other: {cycles}'


def test_the_cli_tables_name_modules_at_or_below_their_package():
    from hexabio_bringup import cli
    from hexabio_studies import commands, study

    for owner, table in (('hexabio_bringup', cli.SUBCOMMANDS),
                         ('hexabio_studies', commands.COMMANDS),
                         ('hexabio_studies', study.STUDIES)):
        for name, (target, _) in table.items():
            module = target.split(':')[0]
            assert module in MODULES, f'{name}: {module} is not a workspace module'
            assert RANKS[_package(module)] <= RANKS[owner], f'{name}: {module} is above {owner}'


def test_the_cli_has_the_studies_commands_through_the_entry_point():
    from hexabio_bringup import cli
    from hexabio_studies import commands

    assert set(commands.COMMANDS) <= set(cli.commands())
    assert set(cli.SUBCOMMANDS).isdisjoint(commands.COMMANDS)


def test_a_hardware_driver_needs_only_hexabio_core():
    """What an FPGA driver implements (HardwareInterface, HardwareState, LegCommand, the
    codes) and the stream table load no other hexabio package."""
    code = ('import sys\n'
            'import hexabio_core.hardware, hexabio_core.streams, hexabio_core.schema\n'
            'print(sorted(m for m in sys.modules if m.startswith("hexabio_")))')
    out = subprocess.run([sys.executable, '-c', code], check=True, capture_output=True,
                         text=True).stdout
    loaded = eval(out)  # a printed list of str
    assert loaded and all(m.startswith('hexabio_core') for m in loaded), loaded
