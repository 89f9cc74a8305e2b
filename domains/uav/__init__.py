"""UAV: a quadrotor flies AirsimDRL's obstacle corridor on MAVLink velocity setpoints (DESIGN 2.3).

* :mod:`domains.uav.env`: the Gymnasium env (``make_env``); :mod:`domains.uav.config`: its knobs;
* :mod:`domains.uav.course`: obstacles, gates, collision, ray casting;
* :mod:`domains.uav.backends` / :mod:`domains.uav.jsbsim_backend`: point-mass and JSBSim F450 dynamics;
* :mod:`domains.uav.mavlink`: the pymavlink setpoint codec and the in-process autopilot;
* :mod:`domains.uav.serve`: ``python -m domains.uav.serve`` runs the vehicle on a UDP MAVLink link;
* :mod:`domains.uav.link`: a client for a real MAVLink vehicle (``MavlinkVehicleClient``);
* :mod:`domains.uav.render`: top-down and side views; ``save_flight_picture``;
* :mod:`domains.uav.pilot`: a scripted pilot (flies toward the next obstacle's opening).

Importing this package is cheap: jsbsim and pymavlink load only when an env is built.
"""

from __future__ import annotations

from domains.base import Domain, Task

__all__ = ["DOMAIN"]


def _task(name: str, env_name: str, description: str) -> Task:
    return Task(
        name=name,
        env_name=env_name,
        entry_point="domains.uav.env:make_env",
        description=description,
        max_episode_steps=None,  # the env truncates itself (600 agent steps by default)
        kwargs={"task": name},
        references=None,  # measured references ship with the harness's data
    )


DOMAIN = Domain(
    name="uav",
    description="Quadrotor obstacle corridor (JSBSim F450 or kinematic) on MAVLink velocity setpoints; gates 7-57 m",
    tasks={
        "corridor": _task("corridor", "UAVCorridor",
                          "fixed course: column, bar, window, curved wall; gate reward 2(1+k/5), -2 crash"),
        "corridor-random": _task("corridor-random", "UAVCorridorRandom",
                                 "obstacle order, positions and shapes drawn per episode"),
    },
    default_task="corridor",
    default_budget=300_000,
)
