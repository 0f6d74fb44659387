"""curlnav.sim: a kinematic simulator for the curl guidance: worlds, simulated sensors, plants
(wheel models), scenario files, the run loop and its pictures.

    from curlnav.sim import load_scenario, run
    result = run(load_scenario("paper-sparse"))
"""

from curlnav.geometry import wrap_angle
from curlnav.sim.kinematics import DiffDriveState, euler_step
from curlnav.sim.plant import IdealPlant, MotorPlant, Plant
from curlnav.sim.runner import RunResult, run
from curlnav.sim.scenario import Scenario, ScenarioError, list_scenarios, load_scenario
from curlnav.sim.sensors import Camera, Lidar
from curlnav.sim.world import Footprint, World, load_barn_csv

__all__ = [
    "Camera",
    "DiffDriveState",
    "Footprint",
    "IdealPlant",
    "Lidar",
    "MotorPlant",
    "Plant",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "World",
    "euler_step",
    "list_scenarios",
    "load_barn_csv",
    "load_scenario",
    "run",
    "wrap_angle",
]
