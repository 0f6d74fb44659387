"""One list of planners: every command's --planner and the configuration's guidance.planner
accept exactly curlnav.planners' registry, read from it (a planner added there is a choice
everywhere), and the runtime's control cycle drives any of them."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from curlnav.cli import build_parser, main
from curlnav.estimation.ekf import Estimate
from curlnav.planners import PLANNERS
from curlnav.planners.apf import PotentialFieldPlanner
from curlnav.runtime.config import ConfigError, config_from_dict
from curlnav.runtime.cycle import control_cycle
from curlnav.runtime.topics import RunTopics

CONFIG = {
    "robot": {"wheel_radius_m": 0.035, "track_m": 0.16, "ticks_per_rev": 1320.0},
    "lidar": {"port": "/dev/ttyACM0"},
    "imu": {"port": "/dev/ttyUSB0"},
    "uwb": {"port": "/dev/ttyACM1"},
    "firmware": {"port": "/dev/ttyACM2"},
    "guidance": {"cruise": 0.5},
}


def _config(**guidance):
    return config_from_dict({**CONFIG, "guidance": {**CONFIG["guidance"], **guidance}}, "robot.toml")


def _planner_options(parser: argparse.ArgumentParser, prog: str = "curlnav"):
    """(command, --planner action, its parser) of every command that has a --planner."""
    for action in parser._actions:
        if "--planner" in action.option_strings:
            yield prog, action, parser
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _planner_options(sub, f"{prog} {name}")


def _accepts(action: argparse.Action, parser: argparse.ArgumentParser, name: str) -> bool:
    if action.choices is not None:
        return name in action.choices
    try:
        action.type(name)  # type: ignore[misc]
    except argparse.ArgumentTypeError:
        return False
    return True


def test_every_planner_option_accepts_exactly_the_registry() -> None:
    found = {prog: (action, parser) for prog, action, parser in _planner_options(build_parser())}
    assert {"curlnav twin", "curlnav bench nav"} <= set(found)
    for prog, (action, parser) in found.items():
        for name in PLANNERS:
            assert _accepts(action, parser, name), (prog, name)
        assert not _accepts(action, parser, "nope"), prog
        if action.choices is not None:
            assert sorted(action.choices) == sorted(PLANNERS), prog
        # the help lists the choices and the default
        assert all(name in action.help for name in PLANNERS), prog
        assert "default curlnav" in action.help, prog


def test_a_planner_added_to_the_registry_is_a_choice_everywhere(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(PLANNERS, "zeta", PotentialFieldPlanner)
    found = list(_planner_options(build_parser()))
    assert found and all(_accepts(action, parser, "zeta") for _, action, parser in found)
    assert _config(planner="zeta").guidance.planner == "zeta"


@pytest.mark.parametrize("argv", [["twin", "paper-sparse"], ["bench", "nav", "--generate", "gap"]])
def test_an_unknown_planner_is_one_line_naming_the_choices(argv, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([*argv, "--planner", "dwb"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--planner" in err and "dwb" in err
    assert all(name in err for name in PLANNERS)


def test_the_configuration_takes_every_registered_planner_and_no_other() -> None:
    for name in PLANNERS:
        assert _config(planner=name).guidance.planner == name
    with pytest.raises(ConfigError, match=r"^robot.toml: guidance.planner: must be one of 'paper', 'curlnav'") as err:
        _config(planner="dwb")
    assert all(repr(name) in str(err.value) for name in PLANNERS)


def test_a_field_constant_the_planner_does_not_take_is_refused_by_its_key() -> None:
    with pytest.raises(ConfigError, match=r"guidance.t0: the 'apf' planner has no such constant \(its settings: k_att"):
        _config(planner="apf", t0=0.3)
    assert _config(planner="curlnav", t0=0.3).guidance.t0 == 0.3


def test_the_control_cycle_drives_a_planner_without_a_curl_field() -> None:
    cfg = _config(planner="apf")
    cycle = control_cycle(cfg, (4.0, 0.0))
    est = Estimate(100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.eye(6), {}, frozenset(), True, "")
    wall = np.column_stack((np.full(5, 1.0), np.linspace(0.3, 0.6, 5)))
    cmd = cycle.step(est, wall)
    assert not cmd.stop and cmd.ttl_ms == 300 and math.isfinite(cmd.left + cmd.right)
    assert cycle.last_result is None  # no field to log
    assert cycle.guidance_config.track == pytest.approx(0.1)  # the robot's own width for the logs
    topics = RunTopics((4.0, 0.0), cycle.guidance_config)
    names = [m[0] for m in topics.cycle(100.0, _scan(), est, wall, cmd, cycle.last_result)]
    assert "/field" not in names and "/scene" in names


def _scan():
    from curlnav.drivers.urg04lx import Scan

    return Scan(np.full(682, 2000, dtype=np.int32), 44, 1, 0, 99.99, 99.99, 0)


def test_a_value_the_planner_refuses_is_named_by_the_configuration_key(monkeypatch: pytest.MonkeyPatch) -> None:
    """control_cycle hands guidance.cruise x robot.max_speed_mps to the planner as its
    cruise_speed, and guidance.clearance_m as clearance: a planner that refuses one is
    reported under the key the file has, before anything opens."""
    import dataclasses

    from curlnav.errors import SettingError

    @dataclasses.dataclass(frozen=True)
    class SlowSettings:
        cruise_speed: float = 0.1
        clearance: float = 0.1

        def __post_init__(self) -> None:
            if self.cruise_speed > 0.2:
                raise SettingError("SlowSettings", "cruise_speed", f"must be at most 0.2 m/s, got {self.cruise_speed}")

    class Slow(PotentialFieldPlanner):
        Settings = SlowSettings  # type: ignore[assignment]

    monkeypatch.setitem(PLANNERS, "slow", Slow)
    with pytest.raises(ConfigError, match=r"^robot.toml: guidance.cruise: must be at most 0.2 m/s, got 0.5$"):
        _config(planner="slow", cruise=0.5)  # 0.5 x the default max_speed_mps 1.0
    assert _config(planner="slow", cruise=0.1).guidance.cruise == 0.1
