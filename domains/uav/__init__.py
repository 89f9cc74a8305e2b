"""UAV: a quadrotor flies AirsimDRL's obstacle corridor on MAVLink velocity setpoints.

* :mod:`domains.uav.env`: the Gymnasium env (``make_env``); :mod:`domains.uav.config`: its knobs;
* :mod:`domains.uav.course`: obstacles, gates, collision, ray casting;
* :mod:`domains.uav.backends` / :mod:`domains.uav.jsbsim_backend`: point-mass and JSBSim F450 dynamics;
* :mod:`domains.uav.mavlink`: the pymavlink setpoint codec and the in-process autopilot;
* :mod:`domains.uav.serve`: ``python -m domains.uav.serve`` runs the vehicle on a UDP MAVLink link;
* :mod:`domains.uav.link`: a client for a real MAVLink vehicle (``MavlinkVehicleClient``);
* :mod:`domains.uav.render`: top-down and side views; ``save_flight_picture``;
* :mod:`domains.uav.pilot`: a scripted pilot (flies toward the next obstacle's opening).

Importing this package is cheap: jsbsim, pymavlink and numba (the range fan's compiled kernel) load
only when an env is built.

The sparse reward is AirsimDRL's (gate k pays 2(1 + k/5), a crash -2) and the dense one adds its
forward-speed shaping. Where the task departs from AirsimDRL (the obstacle order, the curved wall's gap,
no forward bias, a 200-step limit; all :class:`~domains.uav.config.UAVConfig` fields) and why, with the
measurements: docs/uav.md, "Why these settings".
"""

from __future__ import annotations

from domains.base import Domain, Task
from domains.uav.config import UAVConfig

__all__ = ["DOMAIN"]


def _task(name: str, env_name: str, description: str) -> Task:
    return Task(
        name=name,
        env_name=env_name,
        entry_point="domains.uav.env:make_env",
        description=description,
        max_episode_steps=None,  # the env truncates itself (200 agent steps by default)
        kwargs={"task": name},
        references=None,  # measured references ship with the harness's data
        config_class=UAVConfig,
    )


DOMAIN = Domain(
    name="uav",
    description="Quadrotor obstacle corridor (JSBSim F450 or kinematic) on MAVLink velocity setpoints; gates 7-57 m",
    tasks={
        "corridor": _task("corridor", "UAVCorridor",
                          "fixed course: window, column, bar, curved wall; gate reward 2(1+k/5), -2 crash"),
        "corridor-random": _task("corridor-random", "UAVCorridorRandom",
                                 "obstacle order, positions and shapes drawn per episode"),
    },
    default_task="corridor",
    simulator_packages=("jsbsim", "numba", "pymavlink", "numpy"),
)
