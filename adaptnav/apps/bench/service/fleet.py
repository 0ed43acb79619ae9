"""A synthetic fleet on Zenoh: the sensor processes of the service benchmark.

``python -m adaptnav.apps.bench.service.fleet --connect EP --vehicles v0,v1 --rate 100 --duration 60
--t0 T --out puts.npz`` is one client process holding a liveliness token per sensor and putting,
every ``1/rate`` s of wall time, one sample per sensor of every vehicle (a position meter ``gps``, a
velocity meter ``dvl`` and a second position meter ``baro`` of a vehicle moving at constant
velocity, with noise), congestion control BLOCK. Sample ``k`` of sensor ``j`` has the time
:func:`sample_time` ``(t0, k, rate, j)`` and ``seq`` ``k``, so that every estimate can be matched to
the put it answers. It records the wall time (``time.time_ns``) of every put and writes them to
``--out`` when done; a tick that falls behind the schedule is put at once (no sample skipped).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import time

import numpy as np

from adaptnav.apps.bench.service.schedule import SENSORS, sample_time


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--connect", required=True)
    p.add_argument("--prefix", default="adaptnav")
    p.add_argument("--vehicles", required=True, help="comma-separated vehicle names")
    p.add_argument("--rate", type=float, default=100.0, help="samples per second per sensor")
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--t0", type=float, required=True, help="sample time of the first tick")
    p.add_argument("--start-at", type=float, default=None, help="wall time (epoch s) of the first tick")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)

    import zenoh

    from adaptnav.io.zenoh.config import client_config, open_session

    vehicles = args.vehicles.split(",")
    session = open_session(client_config(args.connect))
    publishers = {}
    tokens = []
    for v in vehicles:
        for name, _ in SENSORS:
            key = f"{args.prefix}/{v}/sensor/{name}"
            publishers[v, name] = session.declare_publisher(
                key, encoding=zenoh.Encoding.APPLICATION_JSON, congestion_control=zenoh.CongestionControl.BLOCK)
            tokens.append(session.liveliness().declare_token(f"{args.prefix}/{v}/alive/{name}"))
    rng = random.Random(args.vehicles)  # the same noise for the same vehicles, in every process
    speed = {v: (rng.uniform(-30, 30), rng.uniform(-30, 30)) for v in vehicles}
    n_ticks = math.floor(args.duration * args.rate)
    n = n_ticks * len(vehicles) * len(SENSORS)
    put_ns = np.zeros(n, dtype=np.int64)
    vehicle_index = np.zeros(n, dtype=np.int32)
    sensor_index = np.zeros(n, dtype=np.int8)
    seq = np.zeros(n, dtype=np.int64)
    start = args.start_at if args.start_at is not None else time.time() + 0.5
    i = 0
    try:
        for k in range(n_ticks):
            delay = start + k / args.rate - time.time()
            if delay > 0:
                time.sleep(delay)
            for vi, v in enumerate(vehicles):
                vx, vy = speed[v]
                for j, (name, kind) in enumerate(SENSORS):
                    t = sample_time(args.t0, k, args.rate, j)
                    elapsed = t - args.t0
                    if kind == "position":
                        value = [vx * elapsed + rng.gauss(0, 3), vy * elapsed + rng.gauss(0, 3)]
                    else:
                        value = [vx + rng.gauss(0, 0.1), vy + rng.gauss(0, 0.1)]
                    payload = json.dumps({"t": t, "kind": kind, "value": value, "seq": k})
                    put_ns[i] = time.time_ns()
                    publishers[v, name].put(payload)
                    vehicle_index[i], sensor_index[i], seq[i] = vi, j, k
                    i += 1
    except KeyboardInterrupt:
        pass
    finally:
        np.savez(args.out, put_ns=put_ns[:i], vehicle=vehicle_index[:i], sensor=sensor_index[:i], seq=seq[:i],
                 vehicles=np.array(vehicles), rate=args.rate, t0=args.t0)
        for token in tokens:
            token.undeclare()
        session.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
