"""The package layout keeps physics, orchestration and I/O apart: kernels/ imports
nothing from io/, io/ nothing from Warp (directly or through kernels/ or sweep/)."""

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "pistonnes"


def imported_modules(path: Path) -> set[str]:
    """Absolute names of the modules a file imports (relative imports resolved)."""
    rel = path.relative_to(PKG.parent).with_suffix("")
    package = list(rel.parts[:-1])
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            names.add(mod)
            names.update(f"{mod}.{a.name}" for a in node.names)
    return names


def test_kernels_import_nothing_from_io():
    for path in (PKG / "kernels").glob("*.py"):
        bad = {m for m in imported_modules(path) if m.startswith("pistonnes.io")}
        assert not bad, (path.name, bad)


def test_io_imports_no_warp():
    for path in (PKG / "io").glob("*.py"):
        bad = {
            m
            for m in imported_modules(path)
            if m.split(".")[0] == "warp" or m.startswith(("pistonnes.kernels", "pistonnes.sweep"))
        }
        assert not bad, (path.name, bad)


def test_importing_io_does_not_load_warp():
    mods = sorted(p.stem for p in (PKG / "io").glob("*.py") if p.stem != "__init__")
    code = (
        "import sys\n"
        + "".join(f"import pistonnes.io.{m}\n" for m in mods)
        + "assert 'warp' not in sys.modules, 'warp was loaded'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_loading_a_config_loads_neither_warp_nor_matplotlib():
    """Configs, [sweep] and [plots] included, are validated without Warp or matplotlib
    (pistonnes.config.sweep and pistonnes.config.plots): a service can check a submitted
    config cheaply."""
    smoke = PKG.parent / "configs" / "smoke.toml"
    code = (
        "import sys, pistonnes\n"
        f"cfg = pistonnes.load_config({str(smoke)!r})\n"
        "assert cfg.sweep.size() == 36 and cfg.plots.maps\n"
        "assert not {m.split('.')[0] for m in sys.modules} & {'warp', 'matplotlib'}, 'warp or matplotlib was loaded'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_ci_runs_the_readme_test_command():
    """.ci/run calls the README's test command, word for word."""
    root = PKG.parent
    readme = (root / "README.md").read_text()
    blocks = [b.strip() for b in readme.split("```bash")[1:3]]
    commands = [b.split("```")[0].strip() for b in blocks]
    assert len(commands) == 2 and "pytest" in commands[1] and "pistonnes sweep" in commands[0]
    assert commands[1] in (root / ".ci" / "run").read_text()
