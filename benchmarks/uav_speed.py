"""UAV domain throughput: agent steps/s with random actions per backend, and MAVLink overhead.

    python benchmarks/uav_speed.py [--seconds 5] [--repeats 3] [--backends kinematic,jsbsim]

Reports, per backend, env steps/s (uniform-random actions, resets included, through
``gymnasium.make``) with the MAVLink codec on (the default: each setpoint pymavlink-framed and
decoded by the in-process autopilot) and off (``mavlink=False``), and the codec's own cost per
step: encoding a SET_POSITION_TARGET_LOCAL_NED frame (fast framing and pymavlink's ``pack``),
decoding it (the autopilot's checked fast path and pymavlink's ``decode``), and building the
LOCAL_POSITION_NED telemetry object. Targets: kinematic >= 20,000 steps/s, jsbsim >=
1,000 at a 0.5 s agent step. Timings depend on machine load and on the host's speed, which
drifts on this machine: raw Gymnasium Hopper-v5 (random actions) is measured in every repeat for
scale, and each rate is reported as the median over the repeats with its median ratio to Hopper.
"""

from __future__ import annotations

import argparse
import os
import timeit

import numpy as np
from _speed import hopper_rate, random_action_rate


def env_rate(backend: str, seconds: float, **config) -> tuple[float, float]:
    from domains.uav import DOMAIN

    return random_action_rate(DOMAIN.make("corridor", reward="dense", backend=backend, **config), seconds)


def codec_costs(number: int = 20000) -> dict[str, float]:
    from domains.uav.backends import KinematicBackend
    from domains.uav.mavlink import MiniAutopilot, SetpointCodec

    fast, ref = SetpointCodec(), SetpointCodec(fast=False)
    ap = MiniAutopilot(KinematicBackend())
    frame = fast.encode_velocity(1.0, 1.5, -0.5, 100)

    def per_call(fn) -> float:
        return timeit.timeit(fn, number=number) / number * 1e6

    return {
        "encode (fast framing)": per_call(lambda: fast.encode_velocity(1.0, 1.5, -0.5, 100)),
        "encode (pymavlink pack)": per_call(lambda: ref.encode_velocity(1.0, 1.5, -0.5, 100)),
        "decode+apply (autopilot fast path)": per_call(lambda: ap.take_setpoint_frame(frame)),
        "decode (pymavlink decode)": per_call(lambda: ap.decode_frame(frame)),
        "LOCAL_POSITION_NED object": per_call(ap.local_position),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="measuring time per configuration")
    parser.add_argument("--backends", default="kinematic,jsbsim")
    parser.add_argument("--repeats", type=int, default=3, help="rounds (each measures everything once)")
    args = parser.parse_args()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at start: {load:.2f} on {os.cpu_count()} CPUs; numpy {np.__version__}")
    configs = [(b, m) for b in args.backends.split(",") for m in (True, False)]
    rates: dict[tuple[str, bool], list[float]] = {c: [] for c in configs}
    ratios: dict[tuple[str, bool], list[float]] = {c: [] for c in configs}
    hopper: list[float] = []
    ep_lens: dict[tuple[str, bool], float] = {}
    for _ in range(args.repeats):  # interleaved, so a drift of the host's speed hits every row alike
        hopper.append(hopper_rate(args.seconds))
        for backend, mavlink in configs:
            rate, ep_lens[(backend, mavlink)] = env_rate(backend, args.seconds, mavlink=mavlink)
            rates[(backend, mavlink)].append(rate)
            ratios[(backend, mavlink)].append(rate / hopper[-1])
    print(f"Hopper-v5 raw: {np.median(hopper):,.0f} steps/s (median of {args.repeats}; "
          f"{min(hopper):,.0f}-{max(hopper):,.0f})")
    print(f"{'backend':<10} {'mavlink':<8} {'steps/s':>10} {'x Hopper':>9} {'mean ep len':>12}")
    for c in configs:
        print(f"{c[0]:<10} {str(c[1]):<8} {np.median(rates[c]):>10,.0f} {np.median(ratios[c]):>9.2f} "
              f"{ep_lens[c]:>12.1f}", flush=True)
    print("MAVLink cost per step (us):")
    for name, us in codec_costs().items():
        print(f"  {name:<36} {us:6.2f}")


if __name__ == "__main__":
    main()
