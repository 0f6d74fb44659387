"""The error a user sees: a bad input or set-up they can fix, named in one line.

Any module may raise `CliError`; the command line prints it as `curlnav: <message>` and exits
with status 2. It lives here, not in `curlnav.cli`, so that the code that raises it does not
import the command line (`curlnav.cli.CliError` is the same class, for older imports).
"""

from __future__ import annotations


class CliError(Exception):
    """A user error: printed as `curlnav: <message>`, exit status 2."""
