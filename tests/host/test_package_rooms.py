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


def test_the_tools_that_only_talk_to_the_board_start_without_the_planners():
    """`curlnav monitor` and `curlnav doctor` watch the firmware and the sensors: they must not
    pull in the planners and their compiled kernels (numba: about a second to import on this
    machine, more on a Jetson, and on a loaded one the monitor missed its first handshake)."""
    import subprocess
    import sys

    code = (
        "import sys, curlnav.runtime.monitor, curlnav.doctor.devices, curlnav.runtime.firmware_port\n"
        "print(sorted(m for m in ('numba', 'curlnav.planners', 'curlnav.runtime.cycle') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
