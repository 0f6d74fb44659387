"""`curlnav twin --planner NAME` for every planner of curlnav.planners' registry (the ones the
runtime did not drive before too: apf, and whatever is added there): the real runtime, its
drivers and the firmware in the virtual UNO drive with it, the log says which planner ran, and
`curlnav replay` rebuilds the same cycle from the log."""

from __future__ import annotations

from pathlib import Path

import pytest

from curlnav.cli import main
from curlnav.planners import PLANNERS
from curlnav.runtime.log import read_log


@pytest.mark.parametrize("planner", [name for name in PLANNERS if name != "curlnav"])  # curlnav: every twin test
def test_the_twin_drives_every_registered_planner(
    planner: str, firmware: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["twin", "single-obstacle", "--planner", planner, "--max-time", "2", "--out", str(tmp_path)])
    printed = capsys.readouterr().out
    assert status in (0, 1), printed  # 1: cut at 2 s, before the target
    meta, topics = read_log(tmp_path / "run.mcap")
    assert meta["runtime"]["guidance"]["planner"] == planner
    drives = [c for _, c in topics["/command"] if not c["stop"]]
    assert len(drives) >= 10 and any(c["left"] + c["right"] > 0.2 for c in drives)  # it drove forward
    assert main(["replay", str(tmp_path / "run.mcap")]) == 0
    replayed = capsys.readouterr().out
    assert f"the run's own ({planner} planner)" in replayed
