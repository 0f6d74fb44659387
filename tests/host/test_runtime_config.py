"""The runtime's TOML configuration: a good file loads, every kind of bad key is refused by name."""

from __future__ import annotations

import pytest

from curlnav.runtime.config import ConfigError, load_config

GOOD = """
[robot]
wheel_radius_m = 0.035
track_m = 0.16
ticks_per_rev = 1320

[lidar]
port = "/dev/ttyACM0"
mount_x_m = 0.145
mount_yaw_deg = 0.0

[imu]
port = "/dev/ttyUSB0"

[uwb]
port = "/dev/ttyACM1"

[firmware]
port = "/dev/ttyACM2"
ttl_ms = 300

[guidance]
cruise = 0.5
"""


def write(tmp_path, text):
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_good_config_loads_with_defaults(tmp_path):
    cfg = load_config(write(tmp_path, GOOD))
    assert cfg.robot.ticks_per_rev == 1320.0 and isinstance(cfg.robot.ticks_per_rev, float)
    assert cfg.lidar.port == "/dev/ttyACM0" and cfg.lidar.baudrate == 115200
    assert cfg.firmware.ttl_ms == 300 and cfg.guidance.cruise == 0.5
    assert cfg.guidance.stale_after_s == 0.3 and cfg.imu.calibration == ""


@pytest.mark.parametrize(
    "old,new,key,words",
    [
        ("track_m = 0.16\n", "", "robot.track_m", "is required"),
        ("track_m = 0.16", "track_m = -0.16", "robot.track_m", "positive"),
        ("track_m = 0.16", 'track_m = "wide"', "robot.track_m", "must be float"),
        ("ttl_ms = 300", "ttl_ms = 300.5", "firmware.ttl_ms", "must be int"),
        ("ttl_ms = 300", "ttl_ms = 5000", "firmware.ttl_ms", "50..2000"),
        ("cruise = 0.5", "cruise = 1.5", "guidance.cruise", "0.01..1.0"),
        ("cruise = 0.5", "crusie = 0.5", "guidance.crusie", "unknown key"),
        ('[uwb]\nport = "/dev/ttyACM1"\n', "", "uwb", "section is missing"),
        (
            'port = "/dev/ttyUSB0"',
            'port = "/dev/ttyUSB0"\ncalibration = "nope.bin"',
            "imu.calibration",
            "does not exist",
        ),
        ('port = "/dev/ttyACM0"', 'port = "/dev/ttyACM0"\nbaudrate = 12345', "lidar.baudrate", "baud rate"),
        ("[guidance]", "[gudiance]", "gudiance", "unknown section"),
        ("cruise = 0.5", 'cruise = 0.5\nplanner = "astar"', "guidance.planner", "'paper', 'curlnav', 'apf'"),
        ("ttl_ms = 300", "ttl_ms = 300\ntelemetry_period_ms = 5", "firmware.telemetry_period_ms", "10..1000"),
        ("cruise = 0.5", "cruise = 0.5\nsigma2 = 6.0", "guidance.sigma2", "only the paper's planner"),
        ("cruise = 0.5", "cruise = 0.5\nt0 = -1.0", "guidance.t0", "0.0..100.0"),
    ],
)
def test_bad_config_is_refused_naming_the_key(tmp_path, old, new, key, words):
    assert old in GOOD
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, GOOD.replace(old, new, 1)))
    assert err.value.key == key
    assert key in str(err.value) and words in str(err.value)


def test_broken_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(write(tmp_path, GOOD + "\n[robot\n"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "absent.toml")


def test_curlnav_run_refuses_a_broken_config_before_opening_anything(tmp_path, capsys):
    from curlnav.cli import main

    # the ports do not exist: had anything been opened, the error would name a port instead
    bad = write(tmp_path, GOOD.replace("ttl_ms = 300", "ttl_ms = -1"))
    assert main(["run", "--config", str(bad), "--target", "1,2"]) == 2
    err = capsys.readouterr().err
    assert "firmware.ttl_ms: must be in 50..2000, got -1" in err and "/dev/" not in err


@pytest.mark.parametrize(
    "section,text,words",
    [
        ("firmware", "format = 1\n[[branch]]\nindex = 0\n", "needs [[branch]] tables"),
        ("firmware", "not toml [", "not TOML"),
        ("imu", '{"device": "BNO055", "offsets_hex": "zz"}', "not hexadecimal"),
        ("imu", '{"device": "MPU6050"}', "not a BNO055 calibration file"),
    ],
)
def test_a_calibration_file_that_does_not_read_is_refused_at_load(tmp_path, section, text, words):
    (tmp_path / "cal.file").write_text(text)
    port = {"firmware": 'port = "/dev/ttyACM2"', "imu": 'port = "/dev/ttyUSB0"'}[section]
    with pytest.raises(ConfigError) as err:
        load_config(write(tmp_path, GOOD.replace(port, port + '\ncalibration = "cal.file"', 1)))
    assert err.value.key == f"{section}.calibration" and words in str(err.value)


def test_field_constants_reach_the_planner_the_file_names(tmp_path):
    from curlnav.runtime.cycle import control_cycle

    cfg = load_config(write(tmp_path, GOOD.replace("cruise = 0.5", "cruise = 0.5\nt0 = 0.2\ns0 = 0.5")))
    planner = control_cycle(cfg, (1.0, 0.0)).planner
    assert planner.name == "curlnav" and planner.settings.t0 == 0.2 and planner.settings.s0 == 0.5
    assert planner.settings.h0 == 1.0  # left out: the planner's own default
    paper = GOOD.replace("cruise = 0.5", 'cruise = 0.5\nplanner = "paper"\nsigma2 = 6.0\nt0 = 0.01')
    cycle = control_cycle(load_config(write(tmp_path, paper)), (1.0, 0.0))
    assert cycle.planner.name == "paper"  # the paper's guidance and steering, as printed
    assert cycle.guidance.config.sigma2 == 6.0 and cycle.guidance.config.t0 == 0.01


def test_the_documented_example_configuration_loads():
    from pathlib import Path

    cfg = load_config(Path(__file__).resolve().parents[2] / "docs" / "robot.example.toml")
    assert cfg.guidance.planner == "curlnav" and cfg.robot.max_speed_mps == 0.8
