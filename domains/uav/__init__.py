"""UAV: a quadrotor flies AirsimDRL's obstacle corridor on MAVLink velocity setpoints (DESIGN 2.3).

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

Benchmark tuning (issue 5). The sparse reward is AirsimDRL's (gate k pays 2(1 + k/5), a crash -2)
and the dense one adds its forward-speed shaping. Task settings that differ from AirsimDRL, all in
:class:`~domains.uav.config.UAVConfig`:

* ``layout = "window-column"``: the window wall comes first and the column second (AirsimDRL's
  order is column, bar, window, curved wall). With the column first, a learner that merely avoids
  crashing drifts past it and over the bar into two gates by chance: sparse PPO passed two gates
  (36 normalized, above the demos). Behind a full wall whose hole is off the start line it passes
  none (0 gates through 200k steps on the kinematic backend), while dense PPO completes the course.
* ``curved_wall_gap = 2.4`` m (1.7 before): arriving from the centre line, dense PPO hovered inside
  the curved wall's cup at 1.7 m; at 2.4 m it completes the course (kinematic, by 40k steps).
* ``v_forward_bias = 0`` (AirsimDRL: +0.5 m/s at action 0): with the bias, "avoid crashing"
  drifts forward through the first gates for free; the forward speed spans -1.5 .. 1.5 m/s.
* ``max_steps = 200`` (100 s; AirsimDRL: 600). The dense expert needs about 80 steps; 600 steps
  of dense still penalty after a gate or two made a hovering policy's score a large negative.

The fixed course's window hole is larger and lower than first built (see
:func:`~domains.uav.course.fixed_course`): dense PPO on the JSBSim F450 stopped in front of it.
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
