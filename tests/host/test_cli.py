"""The console entry point itself: installed, versioned, and refusing unknown commands."""

import subprocess
import sys

from curlnav import __version__
from curlnav.cli import main


def test_version_flag(capsys):
    try:
        main(["--version"])
    except SystemExit as exc:
        assert exc.code == 0
    assert __version__ in capsys.readouterr().out


def test_unknown_command_is_refused():
    proc = subprocess.run([sys.executable, "-m", "curlnav", "no-such-command"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "no-such-command" in proc.stderr


def _modules_after(code: str) -> set[str]:
    """The curlnav modules and numpy loaded in a fresh interpreter after `code`."""
    probe = (
        "import sys\n" + code + "\n"
        "print('MODULES', *sorted(m for m in sys.modules if m.startswith(('curlnav', 'numpy'))))"
    )
    proc = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("MODULES")][-1]
    return set(line.split()[1:])


def test_help_imports_no_subcommand_module():
    loaded = _modules_after("from curlnav.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass")
    # the parser, its conventions (curlnav.clikit: standard library only) and the user error
    assert loaded == {"curlnav", "curlnav.cli", "curlnav.clikit", "curlnav.errors"}


def test_a_command_imports_its_own_module_only():
    loaded = _modules_after(
        "from curlnav.cli import main\ntry:\n    main(['proto', 'decode', '--help'])\nexcept SystemExit:\n    pass"
    )
    assert "curlnav.protocol.cli" in loaded
    assert not any(m.startswith(("curlnav.sim", "curlnav.runtime", "curlnav.planners")) for m in loaded)


def test_every_listed_command_registers_its_name_and_help_line():
    from curlnav.cli import COMMAND_MODULES, build_parser

    parser = build_parser()  # every module imported, as for documentation
    sub = next(a for a in parser._actions if a.dest == "command")
    helps = {a.dest: a.help for a in sub._choices_actions}
    for name, _, help_line in COMMAND_MODULES:
        assert name in sub.choices
        assert helps[name] == help_line, f"{name}: the help line in COMMAND_MODULES differs"


def test_bad_usage_of_a_lazily_loaded_command_exits_2(capsys):
    try:
        main(["sim", "--no-such-option"])
    except SystemExit as exc:
        assert exc.code == 2
    else:
        raise AssertionError("an unknown option was accepted")
    assert "--no-such-option" in capsys.readouterr().err


def test_a_bare_module_entry_still_registers_every_command(monkeypatch, capsys):
    import curlnav.cli as cli

    monkeypatch.setattr(cli, "COMMAND_MODULES", ["curlnav.protocol.cli"])
    assert cli.main(["proto", "encode", "STOP"]) == 0
    assert capsys.readouterr().out.strip()


def test_cli_error_is_one_class_whichever_module_it_is_imported_from():
    from curlnav.cli import CliError as from_cli
    from curlnav.errors import CliError

    assert from_cli is CliError
