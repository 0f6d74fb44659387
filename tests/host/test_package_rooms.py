"""The package's rooms: no module but the command line's entry imports curlnav.cli, and no two
subpackages' domain modules import each other (the command-line modules, `cli.py` and `*_cli.py`,
sit on top and may reach across). Read from the source's import statements, lazy imports too."""

import ast
from pathlib import Path

import curlnav

PACKAGE = Path(curlnav.__file__).parent


def _imports(path: Path) -> set[str]:
    """The curlnav modules a file imports, anywhere in it."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("curlnav")}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith("curlnav"):
            module = node.module or ""
            out.add(module)
            out |= {f"{module}.{a.name}" for a in node.names}  # `from curlnav import cli`
    return out


def _room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and (PACKAGE / parts[1]).is_dir() else None


def test_only_the_entry_point_imports_the_command_line():
    users = [
        p.relative_to(PACKAGE).as_posix()
        for p in PACKAGE.rglob("*.py")
        if p.name != "__main__.py" and p != PACKAGE / "cli.py" and "curlnav.cli" in _imports(p)
    ]
    assert users == [], f"import curlnav.errors (CliError) or curlnav.clikit instead: {users}"


def _command_line(p: Path) -> bool:
    return p.name == "cli.py" or p.name.endswith("_cli.py")


def test_no_two_subpackages_import_each_other():
    edges: dict[str, set[str]] = {}
    for p in PACKAGE.rglob("*.py"):
        if _command_line(p):
            continue
        here = _room("curlnav." + ".".join(p.relative_to(PACKAGE).with_suffix("").parts))
        if here is None:
            continue
        for module in _imports(p):
            there = _room(module)
            if there is not None and there != here:
                edges.setdefault(here, set()).add(there)
    cycles = sorted(f"{a} <-> {b}" for a in edges for b in edges[a] if a < b and a in edges.get(b, ()))
    assert cycles == [], cycles
