# SPDX-License-Identifier: Apache-2.0
"""
No import cycle among the modules of ujoint_ros (issue 31): each layer imports only those below.

The graph is read from the source with ``ast``, every ``import`` statement of a module counted,
those inside functions too (an import deferred into a function is how a cycle hides: replay.py
and replay_many.py imported each other so). A module importing a submodule of a package
(``ujoint_ros.bag.mcap``) depends on that submodule, not on the package's ``__init__``, so the
usual package whose ``__init__`` re-exports its submodules' names is no cycle; ``from
ujoint_ros.bag import X`` with X no submodule depends on the ``__init__``.
"""

import ast
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent / 'ujoint_ros'


def module_files(package_dir):
    """Return {dotted module name: path} of every .py file under ``package_dir``."""
    root = package_dir.parent
    modules = {}
    for path in sorted(package_dir.rglob('*.py')):
        parts = list(path.relative_to(root).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts.pop()
        modules['.'.join(parts)] = path
    return modules


def imported_modules(name, path, modules):
    """Return the modules of ``modules`` that module ``name`` (source at ``path``) imports."""
    is_package = path.name == '__init__.py'
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:   # relative: from the package holding the module
                base = name.split('.')
                base = base[:len(base) - node.level + (1 if is_package else 0)]
                source = '.'.join(base + ([node.module] if node.module else []))
            else:
                source = node.module
            # 'from P import X': the submodule P.X if there is one, else P itself.
            targets = []
            for alias in node.names:
                submodule = f'{source}.{alias.name}'
                targets.append(submodule if submodule in modules else source)
        else:
            continue
        for target in targets:
            # 'import a.b.c' where only a.b is ours (c a name in it): the longest known prefix.
            while target and target not in modules:
                target = target.rpartition('.')[0]
            if target and target != name:
                found.add(target)
    return found


def import_graph(package_dir):
    """Return {module: set of modules it imports}, for the package in ``package_dir``."""
    modules = module_files(package_dir)
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def cycles(graph):
    """Return the import cycles of ``graph``: its strongly connected components of two or more."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node):   # Tarjan's algorithm; the package has a few dozen modules
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in graph[node]:
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_ujoint_ros_has_no_import_cycle():
    """Every module of ujoint_ros, and every import in it, counted: no cycle."""
    graph = import_graph(PACKAGE_DIR)
    assert 'ujoint_ros.replay_engine' in graph and 'ujoint_ros.model' in graph
    assert cycles(graph) == []


def test_the_replay_layers_import_downwards():
    """The command line imports the engine and many-logs; many-logs the engine; not back."""
    graph = import_graph(PACKAGE_DIR)
    assert {'ujoint_ros.replay_engine', 'ujoint_ros.replay_many',
            'ujoint_ros.replay_summary'} <= graph['ujoint_ros.replay']
    assert 'ujoint_ros.replay_engine' in graph['ujoint_ros.replay_many']
    for lower in ('ujoint_ros.replay_engine', 'ujoint_ros.replay_summary',
                  'ujoint_ros.replay_many'):
        assert 'ujoint_ros.replay' not in graph[lower], lower
    assert 'ujoint_ros.replay_many' not in graph['ujoint_ros.replay_engine']


def test_a_cycle_through_a_deferred_import_is_found(tmp_path):
    """The check itself: a cycle hidden in a function, and one through a relative import."""
    package = tmp_path / 'pkg'
    (package / 'sub').mkdir(parents=True)
    (package / '__init__.py').write_text('')
    (package / 'a.py').write_text('from pkg import b\n')
    (package / 'b.py').write_text('def f():\n    from pkg.a import thing\n    return thing\n')
    (package / 'c.py').write_text('import os\nimport pkg.sub.d\n')
    (package / 'sub' / '__init__.py').write_text('from .d import name\n')
    (package / 'sub' / 'd.py').write_text('from ..c import other\n')
    # A package re-exporting its submodules, which import one another: no cycle.
    (package / 'ok').mkdir()
    (package / 'ok' / '__init__.py').write_text('from pkg.ok.x import X\nfrom pkg.ok.y import Y\n')
    (package / 'ok' / 'x.py').write_text('from pkg.ok.y import Y\n')
    (package / 'ok' / 'y.py').write_text('import numpy\n')
    graph = import_graph(package)
    assert graph['pkg.b'] == {'pkg.a'}
    assert graph['pkg.sub.d'] == {'pkg.c'}
    assert sorted(cycles(graph)) == [['pkg.a', 'pkg.b'], ['pkg.c', 'pkg.sub.d']]
