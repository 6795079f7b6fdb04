"""What modules import, read from their source with ast (an import inside a function counts
as much as one at the top): the import graph of a package and its circles, for the tests of
how the add-on's layers and the preprocessing's modules depend on one another."""

import ast

from conftest import ROOT


def module_sources(paths):
    """Module name -> (source, package as a list of names) of the modules at `paths`."""
    return {module_name(path): (path.read_text(), list(path.relative_to(ROOT).parent.parts))
            for path in paths}


def module_name(path):
    """The absolute name of the module at `path` (a package: its folder's)."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source, package, modules):
    """
    The modules of `modules` (absolute names) that `source`, a module of `package` (a list of
    names), imports by name: for ``from X import a`` the module X.a where there is one, else
    X. The packages above a module, which Python runs first, do not count: a package's
    ``__init__`` imports its modules only inside ``register()``.
    """
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            yield from (alias.name for alias in node.names if alias.name in modules)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                named = f"{module}.{alias.name}"
                if named in modules:
                    yield named
                elif module in modules:
                    yield module


def circle(imports):
    """One circle of `imports` (module -> the modules it imports) as [a, b, ..., a], or
    None when there is none."""
    state = {}  # module -> "open" while on the path, "done" after

    def visit(module, path):
        state[module] = "open"
        for target in sorted(imports[module]):
            if state.get(target) == "open":
                return path[path.index(target):] + [module, target]
            if target not in state:
                found = visit(target, path + [module])
                if found:
                    return found
        state[module] = "done"
        return None

    for module in sorted(imports):
        if module not in state:
            found = visit(module, [])
            if found:
                return found
    return None


def import_graph(sources):
    """module -> the modules it imports, of `sources` (module name -> (source, package))."""
    return {name: set(imported_modules(source, package, sources)) - {name}
            for name, (source, package) in sources.items()}
