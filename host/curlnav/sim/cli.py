"""`curlnav sim`: run one scenario and write its picture and numbers.

    curlnav sim --list
    curlnav sim SCENARIO [--out DIR] [--animate] [--plant ideal|motor | --firmware] [--max-time S]

Exit status 0 when the run does what the scenario expects (its [expect] table), 1 when not,
2 for a usage or scenario-file error.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from curlnav.clikit import add_force_option, output_folder
from curlnav.errors import CliError

# What a run writes into its output folder (checked before it starts: see open_scenario).
SIM_RESULTS = ("result.json", "trajectory.png", "trajectory.gif")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sim",
        help="run a simulated scenario (the paper's figures and more)",
        description="Run a scenario in the kinematic simulator; write trajectory.png and "
        "result.json (and trajectory.gif with --animate) to the output folder.",
    )
    p.add_argument("scenario", nargs="?", help="a packaged scenario name or a path to a .toml")
    p.add_argument("--list", action="store_true", help="list the packaged scenarios")
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="output folder (default out/sim/SCENARIO, replaced by each run)"
    )
    add_force_option(p)
    p.add_argument("--animate", action="store_true", help="also write trajectory.gif")
    p.add_argument(
        "--plant",
        choices=("ideal", "motor", "firmware"),
        help="wheel model (default: the scenario's, usually ideal); firmware: wheel "
        "speeds from the real firmware in the virtual UNO",
    )
    p.add_argument(
        "--firmware",
        nargs="?",
        const="",
        metavar="ELF",
        help="the firmware ELF to run (as in vuno, calibrate and twin); implies "
        "--plant firmware (default build/firmware/curlnav.elf)",
    )
    p.add_argument(
        "--max-time", type=float, metavar="S", help="stop after S simulated seconds (default: the scenario's)"
    )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    # Imported here so that `curlnav --help` does not pay for numpy and matplotlib.
    from curlnav.sim.scenario import ScenarioError, list_scenarios, load_scenario

    if args.list:
        for path in list_scenarios():
            try:
                title = load_scenario(path).title
            except ScenarioError as exc:
                title = f"(broken: {exc})"
            print(f"{path.stem:<20} {title}")
        return 0
    if not args.scenario:
        raise CliError("sim: give a SCENARIO (name or .toml path), or --list")
    if args.firmware is not None and args.plant not in (None, "firmware"):
        raise CliError(f"sim: --firmware and --plant {args.plant} both choose the wheel model; give one")
    if args.plant == "firmware" or args.firmware is not None:
        args.plant, args.firmware = None, args.firmware or None
        firmware = True
    else:
        firmware = False
    results = SIM_RESULTS if args.animate else SIM_RESULTS[:2]
    scenario, out = open_scenario("sim", args.scenario, args.max_time, args.out, results=results, force=args.force)

    from curlnav.sim.plot import animate_trajectory, plot_trajectory
    from curlnav.sim.runner import run

    plant = scenario.make_plant(args.plant)
    plant_errors: tuple[type[Exception], ...] = ()
    if firmware:
        from curlnav.sim.vuno import FirmwarePlant, VunoError

        plant, plant_errors = (FirmwarePlant(scenario.cruise_speed, args.firmware), (VunoError,))
    try:
        result = run(
            scenario, plant, max_time=args.max_time, record_hits=args.animate and scenario.sensing == "sensors"
        )
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    except plant_errors as exc:
        raise CliError(f"sim --firmware: {exc}") from None
    finally:
        getattr(plant, "close", lambda: None)()
    summary = result.summary()
    (out / "result.json").write_text(json.dumps(summary, indent=2) + "\n")
    png = plot_trajectory(result, out / "trajectory.png")
    print(
        f"{scenario.name}: {summary['outcome']} in {summary['simulated_time_s']:g} s "
        f"({summary['steps']} steps), path {summary['path_length_m']:.2f} m, straight line "
        f"{summary['straight_line_m']:.2f} m, {summary['mode_switches']} mode switches, "
        f"compute median {summary['compute_us_median']} us max {summary['compute_us_max']} us,"
        f" plant {summary['plant']}"
    )
    print(f"picture: {png}")
    print(f"numbers: {out / 'result.json'}")
    if args.animate:
        print(f"animation: {animate_trajectory(result, out / 'trajectory.gif')}")
    return report_expectation(result)


def report_expectation(result) -> int:
    """Print whether a run met its scenario's expectation; the exit status (0 met, 1 not)."""
    if not result.expectation_met:
        for problem in result.expectation_problems:
            print(f"NOT AS EXPECTED: {problem}")
        return 1
    print(f"as expected ({' or '.join(result.scenario.expect.outcomes)})")
    return 0


def open_scenario(
    command: str,
    name: str,
    max_time: float | None,
    out: Path | None,
    *,
    results: tuple[str, ...] = ("result.json", "trajectory.png"),
    force: bool = False,
):
    """The scenario and the output folder a run command writes to, or a CliError naming the
    command and what is wrong (a bad --max-time, a bad scenario file, a folder it cannot make
    or write in, `results` already in a folder the user named, unless `force`). The default
    folder, out/COMMAND/SCENARIO, holds the latest run and is replaced."""
    from curlnav.sim.scenario import ScenarioError, load_scenario

    if max_time is not None and not (math.isfinite(max_time) and max_time > 0):
        raise CliError(f"{command}: --max-time must be a positive number of seconds, got {max_time}")
    try:
        scenario = load_scenario(name)
    except ScenarioError as exc:
        raise CliError(str(exc)) from None
    if command == "twin" and scenario.world.has_movers:
        # The twin's fake LIDAR and its world step run on the runtime's clocks, which do not
        # reach the world's movers: they would stand still at their first points.
        raise CliError(
            f"twin: scenario {scenario.name!r} has moving obstacles, which the twin does not move; "
            f"run it with 'curlnav sim {name}'"
        )
    default = out is None
    out = Path("out") / command / scenario.name if out is None else Path(out)
    output_folder(out, f"{command}: --out", results, force=force, replace=default)
    return scenario, out
