"""Installing a generated system file (a udev rules file, a systemd unit): write it, then have
the system's tool reload it when the file went where that tool reads from."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from curlnav.errors import CliError


def install_file(path: Path, text: str, command: str, system_dir: Path, reload: list[list[str]]) -> bool:
    """Write `text` to `path` (a CliError naming `command` when it cannot: run with sudo); when
    `path` is in `system_dir` and the tool (reload[i][0]) is installed, run each reload command,
    printing a failure's message. Returns whether the reloads ran."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    except OSError as exc:
        raise CliError(f"{command}: cannot write {path}: {exc.strerror} (run with sudo)") from None
    print(f"wrote {path}")
    tool = shutil.which(reload[0][0]) if reload else None
    if tool is None or path.parent != system_dir:
        return False
    for cmd in reload:
        cmd = [tool, *cmd[1:]]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode:
            print(f"{' '.join(cmd)}: {done.stderr.strip() or 'failed'}")
    return True
