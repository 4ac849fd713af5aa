"""The viscover_ros package has no import cycle, and nothing in it imports the CLI.

Every import statement of every module (at module level and inside functions: a deferred
import is still a dependency) is parsed with ast and resolved to the package's modules: an
import of ``pkg.mod`` depends on ``pkg.mod``, ``from pkg import name`` on ``pkg.name`` when that
is a module and on ``pkg`` otherwise. The graph must be acyclic; the CLI (``viscover_ros.cli``)
sits on top: it may import everything, nothing imports it.
"""

import ast
import functools

from helpers import REPO

PACKAGE = REPO / 'viscover_ros'
CLI = 'viscover_ros.cli'


def module_names():
    """Return {module name: source path} of every module of the package."""
    out = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = list(path.relative_to(REPO).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        out['.'.join(parts)] = path
    return out


def dependencies(name, path, modules):
    """Return the package modules that ``name`` (source ``path``) imports."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    deps = set()
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')
                anchor = anchor[:len(anchor) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            for a in node.names:
                sub = f'{base}.{a.name}'
                targets.append(sub if sub in modules else base)
        for t in targets:
            while t and t not in modules:  # `import viscover_ros.core.x` names a module
                t = t.rpartition('.')[0]
            if t and t != name:
                deps.add(t)
    return deps


@functools.lru_cache(maxsize=1)
def graph():
    """Return {module: the package modules it imports} (parsed once per session)."""
    modules = module_names()
    return {name: dependencies(name, path, modules) for name, path in modules.items()}


def find_cycle(edges):
    """Return one cycle [a, b, ..., a] of the directed graph, or None."""
    state = {}
    stack = []

    def visit(n):
        state[n] = 'open'
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 'open':
                return stack[stack.index(m):] + [m]
            if m not in state:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        state[n] = 'done'
        return None

    for n in sorted(edges):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_the_import_graph_is_read_correctly():
    edges = graph()
    assert len(edges) > 40
    # a few dependencies that exist, at module level and inside a function
    assert 'viscover_ros.core.params' in edges[CLI]
    assert 'viscover_ros.core.reward' in edges['viscover_ros.core.planner']
    assert 'viscover_ros.core.episode' in edges['viscover_ros.experiments.runner']
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b'}, 'b': set(), 'c': {'a', 'b'}}) is None


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, ' -> '.join(cycle)


def test_nothing_imports_the_cli():
    users = sorted(n for n, deps in graph().items() if CLI in deps)
    assert users == [], users
