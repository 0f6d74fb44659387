"""The command line at its edges, as a user meets it: outputs checked before the work starts
and never written over without --force, bad values and bad files named in one line (exit
status 2, no traceback), options that do not apply refused, commands that did nothing not
reporting success, no litter from a run that never started."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from curlnav.cli import main

REPO = Path(__file__).resolve().parents[2]
EXAMPLE_CONFIG = REPO / "docs" / "robot.example.toml"


def _run(capsys, *argv) -> tuple[int, str, str]:
    """One command line in this process; an exception escaping it is a traceback (a failure)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def refused(capsys, *argv, words=()) -> str:
    code, out, err = _run(capsys, *argv)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (argv, code, out, err)
    assert len(lines) == 1 and lines[0].startswith("curlnav"), err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def _unchanged(*paths):
    """Snapshot of files: compare before and after a refused command."""
    return [(p.read_bytes(), p.stat().st_mtime_ns) for p in paths]


# ---- outputs: checked first, kept unless --force ---------------------------------------------


def test_sim_keeps_an_earlier_result_unless_forced(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    earlier = out / "result.json"
    earlier.write_text('{"mine": true}\n')
    before = _unchanged(earlier)
    refused(capsys, "sim", "single-obstacle", "--out", out, words=("--out", "result.json", "--force"))
    assert _unchanged(earlier) == before and not (out / "trajectory.png").exists()
    code, stdout, _ = _run(capsys, "sim", "single-obstacle", "--out", out, "--max-time", "1", "--force")
    assert code == 1 and "timeout" in stdout  # ran (and stopped early, as asked)
    assert json.loads(earlier.read_text())["outcome"] == "timeout"


def test_sim_default_folder_holds_the_latest_run(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        code, _, err = _run(capsys, "sim", "single-obstacle", "--max-time", "0.5")
        assert code == 1, err
    assert (tmp_path / "out" / "sim" / "single-obstacle" / "result.json").is_file()


@pytest.mark.parametrize("command", ["sim", "twin"])
def test_an_output_folder_that_cannot_be_written_is_refused_before_the_run(tmp_path, capsys, command):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    refused(capsys, command, "single-obstacle", "--out", a_file, words=("is a file",))
    refused(capsys, command, "single-obstacle", "--out", a_file / "sub", words=("is a file",))
    (tmp_path / "o" / "trajectory.png").mkdir(parents=True)
    refused(
        capsys, command, "single-obstacle", "--out", tmp_path / "o", "--force", words=("trajectory.png", "is a folder")
    )


def test_twin_keeps_an_earlier_run(tmp_path, capsys):
    log = tmp_path / "run.mcap"
    log.write_bytes(b"an earlier run's log")
    before = _unchanged(log)
    refused(capsys, "twin", "single-obstacle", "--out", tmp_path, words=("run.mcap", "--force"))
    assert _unchanged(log) == before


def test_bench_nav_checks_every_output_before_the_first_world(tmp_path, capsys):
    quick = ("bench", "nav", "--generate", "gap", "--count", "1", "--quiet", "--jobs", "1")
    report = tmp_path / "nav.json"
    report.write_text("{}\n")
    before = _unchanged(report)
    refused(capsys, *quick, "--out", report, words=("--out", "nav.json", "already exists"))
    refused(capsys, *quick, "--markdown", report, words=("--markdown", "already exists"))
    refused(capsys, *quick, "--out", tmp_path, words=("is a folder",))
    refused(capsys, *quick, "--markdown", report / "x.md", words=("is a file",))
    plots = tmp_path / "plots"
    plots.mkdir()
    (plots / "world-0.png").write_bytes(b"png")
    refused(capsys, *quick, "--plot", plots, words=("--plot", "not empty"))
    refused(capsys, *quick, "--plot", report, words=("is a file",))
    assert _unchanged(report) == before
    # with two planners, each one's report is checked
    (tmp_path / "nav-apf.json").write_text("{}")
    refused(
        capsys, *quick, "--planner", "curlnav,apf", "--out", tmp_path / "nav-{planner}.json", words=("nav-apf.json",)
    )


def test_replay_checks_its_log_and_keeps_an_earlier_picture(tmp_path, capsys):
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    refused(capsys, "replay", empty, words=("empty.mcap", "empty"))
    refused(capsys, "replay", tmp_path, words=("folder",))
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(b"\x89MCAP0\r\n")  # the magic and nothing else
    refused(capsys, "replay", tiny, words=("tiny.mcap", "not a readable MCAP log"))
    picture = tmp_path / "out" / "replay.png"
    picture.parent.mkdir()
    picture.write_bytes(b"an earlier replay")
    tiny2 = tmp_path / "t2.mcap"
    tiny2.write_bytes(b"\x89MCAP0\r\n\x01")
    refused(capsys, "replay", tiny2, "--out", picture.parent, words=("replay.png", "--force"))
    assert picture.read_bytes() == b"an earlier replay"


def test_calibrate_checks_its_outputs_before_the_sweep(tmp_path, capsys):
    earlier = tmp_path / "calibration.toml"
    earlier.write_text("# the robot's calibration from last week\n")
    before = _unchanged(earlier)
    # refused before any harness starts (--firmware names nothing: it is never reached)
    refused(
        capsys,
        "calibrate",
        "--vuno",
        "--firmware",
        tmp_path / "none.elf",
        "--out",
        tmp_path,
        words=("calibration.toml", "--force"),
    )
    assert _unchanged(earlier) == before
    refused(capsys, "calibrate", "--vuno", "--firmware", tmp_path / "none.elf", "--out", earlier, words=("is a file",))
    refused(capsys, "calibrate", "--vuno", "--load", tmp_path, words=("--load", "folder"))
    refused(capsys, "calibrate", "--port", "/dev/nonexistent", "--seed", "2", words=("--seed", "--vuno"))


def test_imu_calibration_checks_where_it_saves_before_waiting(tmp_path, capsys):
    earlier = tmp_path / "imu.json"
    earlier.write_text("{}")
    refused(
        capsys, "imu-calibration", "--port", "/dev/nonexistent", "--save", earlier, words=("--out", "already exists")
    )
    refused(capsys, "imu-calibration", "--port", "/dev/nonexistent", "--save", tmp_path, words=("--out", "is a folder"))


def test_evaluations_keep_named_results(tmp_path, capsys):
    metrics = tmp_path / "metrics.json"
    metrics.write_text("{}")
    refused(capsys, "estimation-eval", "--out", tmp_path, words=("metrics.json",))
    png = tmp_path / "camera.png"
    png.write_bytes(b"png")
    refused(capsys, "camera-eval", "--out", png, words=("camera.png", "already exists"))
    refused(capsys, "lidar-replay", "--out", png, words=("camera.png", "already exists"))


def test_run_keeps_an_existing_log_and_leaves_none_when_it_never_started(tmp_path, capsys):
    earlier = tmp_path / "earlier.mcap"
    earlier.write_bytes(b"yesterday's run")
    refused(
        capsys,
        "run",
        "--config",
        EXAMPLE_CONFIG,
        "--target",
        "1,2",
        "--log",
        earlier,
        words=("--out", "already exists"),
    )
    assert earlier.read_bytes() == b"yesterday's run"
    # the example's ports do not exist here; with the pre-run checks skipped the run fails at
    # its first port, names the device, and leaves no log
    skips = [
        a for s in ("lidar", "imu", "uwb", "firmware") for c in ("port", "device") for a in ("--skip-check", f"{s}.{c}")
    ]
    log = tmp_path / "new.mcap"
    code, _, err = _run(capsys, "run", "--config", EXAMPLE_CONFIG, "--target", "-1,2", "--log", log, *skips)
    assert code == 1 and "Traceback" not in err  # a run-time failure
    assert err.splitlines()[-1].startswith("curlnav: run: the firmware on")
    assert not log.exists()


# ---- bad values and bad files: one line, exit 2 ----------------------------------------------


@pytest.mark.parametrize(
    "argv, words",
    [
        (["proto", "encode", "DRIVE", "--left", "nan", "--right", "0", "--ttl-ms", "100"], ("--left", "finite")),
        (["proto", "encode", "DRIVE", "--left", "inf", "--right", "0", "--ttl-ms", "100"], ("--left",)),
        (
            [
                "proto",
                "encode",
                "SET_CALIBRATION",
                "--branch",
                "0",
                "--c0",
                "nan",
                "--c1",
                "1",
                "--c2",
                "0",
                "--c3",
                "0",
                "--deadband-pwm",
                "3",
            ],
            ("--c0", "finite"),
        ),
        (["fake-device", "bno055", "--heading", "nan"], ("--heading",)),
        (["fake-device", "bno055", "--turn-rate", "inf"], ("--turn-rate",)),
        (["fake-device", "bno055", "--seconds", "inf"], ("--max-time",)),
        (["bench", "nav", "--generate", "gap", "--count", "1", "--set", "t0=nan"], ("t0",)),
        (
            ["bench", "nav", "--generate", "gap", "--count", "1", "--set", "cruise_speed=-2"],
            ("cruise_speed", "positive"),
        ),
        (["bench", "nav", "--generate", "gap", "--count", "1", "--sweep", "margin=0.1,-1"], ("margin",)),
        (["imu-calibration", "--port", "/dev/null", "--save", "x.json", "--timeout", "nan"], ("--max-time",)),
        (["sim", "single-obstacle", "--max-time", "nan"], ("--max-time",)),
        (["twin", "single-obstacle", "--max-time", "inf"], ("--max-time",)),
        (["calibrate", "--vuno", "--min-r2", "nan"], ("--min-r2",)),
    ],
)
def test_non_finite_and_nonsense_values_are_refused(capsys, argv, words):
    refused(capsys, *argv, words=words)


def test_empty_files_and_folders_where_a_file_is_expected(tmp_path, capsys):
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    refused(capsys, "sim", tmp_path, words=(str(tmp_path),))
    refused(capsys, "run", "--config", tmp_path, "--target", "1,2", words=(str(tmp_path),))
    refused(capsys, "fake-device", "urg", "--replay", tmp_path, words=(str(tmp_path),))
    refused(capsys, "lidar-replay", "--log", tmp_path, words=("folder",))
    empty_log = tmp_path / "exp.dat"
    empty_log.write_text("")
    refused(capsys, "lidar-replay", "--log", empty_log, words=("empty",))
    refused(capsys, "calibrate", "--vuno", "--load", empty, words=("empty",))


# ---- options that do not apply, commands that did nothing ------------------------------------


@pytest.mark.parametrize(
    "argv, words",
    [
        (["proto", "encode", "STOP", "--left", "0.5"], ("STOP", "--left")),
        (["proto", "encode", "HELLO", "--ttl-ms", "5"], ("HELLO", "--ttl-ms")),
        (["fake-device", "bno055", "--position", "1,2,3"], ("--position", "dwm1001")),
        (["fake-device", "dwm1001", "--heading", "90"], ("--heading", "bno055")),
        (["fake-device", "urg", "--pose", "0,0,0"], ("--pose", "--scenario")),
        (["bench", "nav", "--generate", "gap", "--count", "1", "--plot-all"], ("--plot-all",)),
        (["sim", "single-obstacle", "extra"], ("extra",)),
        (["proto", "decode", ""], ("no frame",)),
        (["proto", "decode", "00", "00"], ("no frame",)),
        (["proto", "decode", "zz"], ("not hex",)),
    ],
)
def test_what_does_not_apply_or_did_nothing_is_refused(capsys, argv, words):
    refused(capsys, *argv, words=words)


def test_proto_examples_work(capsys):
    code, out, _ = _run(capsys, "proto", "encode", "HELLO")  # README: the frame to send
    assert code == 0 and out.strip().endswith("00")
    code, out, _ = _run(capsys, "proto", "decode", out.strip())
    assert code == 0 and json.loads(out)["message"] == "HELLO"
    code, out, _ = _run(capsys, "proto", "decode", "0102")  # a bad frame: JSON error, status 1
    assert code == 1 and "error" in json.loads(out)


def test_one_name_per_idea_and_the_old_spellings_still_parse(capsys):
    from curlnav.cli import build_parser

    parser = build_parser()
    sub = {a.dest: a for a in parser._actions if a.dest == "command"}["command"].choices
    for command, new, old in (
        ("run", "--max-time", "--duration"),
        ("run", "--out", "--log"),
        ("monitor", "--max-time", "--duration"),
        ("vuno", "--max-time", "--duration"),
        ("fake-device", "--max-time", "--seconds"),
        ("imu-calibration", "--max-time", "--timeout"),
        ("imu-calibration", "--out", "--save"),
    ):
        help_text = sub[command].format_help()
        assert new in help_text and not re.search(re.escape(old) + r"(?![\w-])", help_text), (command, old)
        assert sub[command]._option_string_actions[old] is sub[command]._option_string_actions[new]
    refused(capsys, "vuno", "--duration", "nan", words=("--max-time",))


def _leaf_parsers(parser):
    """Every parser that runs a command (`curlnav sim`, `curlnav bench nav`, ...)."""
    import argparse

    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        return [parser]
    return [leaf for a in subs for sub in dict.fromkeys(a.choices.values()) for leaf in _leaf_parsers(sub)]


def test_every_help_shows_an_example_and_the_defaults():
    from curlnav.cli import build_parser
    from curlnav.clikit import EXAMPLES

    leaves = {p.prog: p for p in _leaf_parsers(build_parser())}
    assert set(EXAMPLES) <= set(leaves)
    for prog, parser in leaves.items():
        text = parser.format_help()
        assert f"example: {EXAMPLES[prog]}\n" in text, prog
        for action in parser._actions:
            if (
                action.option_strings
                and action.default not in (None, False, [], "==SUPPRESS==")
                and action.help != "==SUPPRESS=="
                and action.dest != "help"
            ):
                assert "default" in action.help, (prog, action.option_strings)
    assert "--seed SEED           fault generator seed (default 1)" in leaves["curlnav vuno"].format_help()


def test_negative_numbers_are_values(capsys):
    code, out, _ = _run(capsys, "proto", "encode", "DRIVE", "--left", "-0.5", "--right", "-1", "--ttl-ms", "100")
    assert code == 0
    code, out, _ = _run(capsys, "proto", "decode", out.strip())
    assert json.loads(out)["readable"] == {"left": -0.500015, "right": -1.0}


def test_a_real_process_prints_one_line_and_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "curlnav", "proto", "encode", "DRIVE", "--left", "nan", "--right", "0", "--ttl-ms", "1"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("curlnav: --left")


def test_monitor_on_a_port_that_never_answers_does_not_report_success(tmp_path):
    import pty

    master, slave = pty.openpty()  # a serial line with nothing on the other end
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "curlnav", "monitor", "--port", os.ttyname(slave), "--count", "2", "--plain"],
            capture_output=True,
            text=True,
            timeout=60,
        )
    finally:
        os.close(master)
        os.close(slave)
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert "handshakes 0" in proc.stdout and "never answered" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_missing_extra_is_named_with_its_install_line(tmp_path):
    # matplotlib blocked, as in `pip install .` without [plots]
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from curlnav.cli import main\n"
        f"raise SystemExit(main(['sim', 'single-obstacle', '--max-time', '0.5', '--out', {str(tmp_path)!r}]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip() == (
        "curlnav: this command needs matplotlib, which is not installed: pip install 'curlnav[plots]'"
    )


@pytest.mark.parametrize("failure", ["driver", "firmware link"])
def test_a_device_failure_in_the_twin_is_one_line_and_exit_1(monkeypatch, tmp_path, capsys, failure):
    """A driver or the firmware link failing while the twin runs is a run-time failure: one
    line naming it, exit status 1, no traceback (it used to escape as a traceback)."""
    import curlnav.runtime.twin as twin
    from curlnav.cli import main
    from curlnav.drivers import DriverError
    from curlnav.runtime.firmware_port import FirmwareLinkLost

    def fails(*args, **kwargs):
        if failure == "driver":
            raise DriverError("/dev/pts/9", "no reply to MD within 0.5 s")
        raise FirmwareLinkLost("firmware: link lost (no telemetry for 0.3 s)")

    monkeypatch.setattr(twin, "run_twin", fails)
    assert main(["twin", "paper-sparse", "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("curlnav: twin: ") and "Traceback" not in err[0]
    assert ("no reply to MD" if failure == "driver" else "link lost") in err[0]
    assert err[0].removeprefix("curlnav: ") in (tmp_path / "out" / "run.log").read_text()  # and in the run's log


def test_the_runtime_log_writes_to_the_stderr_of_the_moment(monkeypatch, tmp_path):
    """A command configures logging to stderr; a later caller that swaps stderr (a test's
    capture, a redirect) gets the later warnings, not a 'Logging error' about a closed file."""
    import io
    import logging

    from curlnav.runtime.cli import configure_logging

    first = io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    configure_logging("info", tmp_path / "run.log")
    first.close()
    second = io.StringIO()
    monkeypatch.setattr(sys, "stderr", second)
    logging.getLogger("curlnav.drivers").warning("bno: retried a read")
    assert "bno: retried a read" in second.getvalue() and "Logging error" not in second.getvalue()
    configure_logging("warning", None)
