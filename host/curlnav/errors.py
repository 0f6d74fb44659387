"""The error a user sees: a bad input or set-up they can fix, named in one line.

Any module may raise `CliError`; the command line prints it as `curlnav: <message>` and exits
with status 2. It lives here, not in `curlnav.cli`, so that the code that raises it does not
import the command line (`curlnav.cli.CliError` is the same class, for older imports).
"""

from __future__ import annotations


class CliError(Exception):
    """A user error: printed as `curlnav: <message>`, exit status 2."""


class SettingError(ValueError):
    """A value an object refuses for one of its fields (`GuidanceConfig.t0 must be at least 0`).

    `field` is the field's name, `problem` what is wrong with the value ("must be at least 0,
    got -1.0"). A loader that filled the field from a key of its own (a TOML key, a `--set`)
    catches it and names that key: `guidance.t0: must be at least 0, got -1.0`."""

    def __init__(self, owner: str, field: str, problem: str, message: str | None = None):
        super().__init__(message or f"{owner}.{field} {problem}")
        self.owner, self.field, self.problem = owner, field, problem
