"""The package's layers (docs/architecture.md): no import cycle, no import up or sideways."""

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pistonnes"


def layers() -> dict[str, int]:
    """Package -> layer, from the table of docs/architecture.md."""
    table = {}
    for line in (ROOT / "docs" / "architecture.md").read_text().splitlines():
        m = re.match(r"\|\s*(\d+)\s*\|(.*?)\|", line)
        if m:
            for name in re.findall(r"`([\w.]+)`", m.group(2)):
                table[name] = int(m.group(1))
    return table


def modules() -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, whether it is a package's __init__)."""
    found = {}
    for f in PACKAGE.rglob("*.py"):
        parts = list(f.relative_to(ROOT).with_suffix("").parts)
        init = parts[-1] == "__init__"
        found[".".join(parts[:-1] if init else parts)] = (f, init)
    return found


def imports(mods) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its file (in functions too)."""
    graph = {}
    for name, (f, init) in mods.items():
        targets = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = name.split(".") if init else name.split(".")[:-1]
                if node.level:
                    base = base[: len(base) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                names = [f"{module}.{a.name}" for a in node.names]
                targets.update(n if n in mods else module for n in names)
            elif isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
        graph[name] = set()
        for t in targets:
            while t not in mods and "." in t:
                t = t.rsplit(".", 1)[0]
            if t in mods and t != name:
                graph[name].add(t)
    return graph


def package_of(module: str, table: dict[str, int]) -> str:
    """The longest entry of the layer table that holds ``module``."""
    held = [p for p in table if module == p or module.startswith(p + ".")]
    assert held, f"{module}: in no layer of docs/architecture.md"
    return max(held, key=len)


def cycles(graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_cycle():
    """No module reaches itself through imports, lazy ones in functions included."""
    assert cycles(imports(modules())) == []


def test_every_import_goes_down_the_layers():
    """A module imports only its own package's modules and those of lower layers."""
    table = layers()
    assert {"pistonnes.model", "pistonnes.kernels", "pistonnes.cli"} <= set(table)
    wrong = []
    for source, targets in imports(modules()).items():
        own = package_of(source, table)
        for target in targets:
            theirs = package_of(target, table)
            if theirs != own and table[theirs] >= table[own]:
                wrong.append(f"{source} (layer {table[own]}) imports {target} (layer {table[theirs]})")
    assert wrong == [], "\n".join(sorted(wrong))


def test_the_checks_catch_a_cycle_and_an_upward_import():
    """The checks can fail: a two-module cycle is found, and so is a kernel importing the
    command line."""
    assert cycles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [["a", "b"]]
    table = layers()
    assert table[package_of("pistonnes.cli.main", table)] > table[package_of("pistonnes.kernels.eom", table)]


def test_no_module_shadows_a_standard_library_module():
    """No module file of the package has the name of a standard-library module (a reader
    of ``statistics.mean`` should not have to ask which one); packages, always imported
    by their full names (``pistonnes.io``), may (docs/architecture.md)."""
    import sys

    files = [n for n, (_, init) in modules().items() if not init]
    clash = sorted(n for n in files if n.rsplit(".", 1)[-1] in sys.stdlib_module_names)
    assert clash == []
