#!/usr/bin/env python3
"""A rogue zenoh peer: what can someone who reaches a supervisor's port see and do?

It connects to ENDPOINT as a zenoh client (eclipse-zenoh, an implementation independent of
mrm's own), optionally with an `mrm certs` host identity (`--identity DIR`: the directory's
`zenoh.json5`, as zenoh's own tools would use it), then for `--seconds`:

- listens on `mrm/**`, on the target host's and the target joint's keys and on its own
  joint's measurements (only what comes from elsewhere, not its own publications) and counts
  what arrives, per kind of key;
- forges what would steer the run if it were let through: hellos, exit reports and spawn
  failures in the target host's name, end-run and kill orders to the target host, measurement
  frames down to the target joint, huge torque commands up from it, and liveliness tokens
  posing as the run's supervisor and as the target host.

It prints one JSON object: whether the session opened, the error if not, what it received,
and how many forgeries it attempted. `tests/secure_hosts.rs` runs it inside the module host's
network namespace; against your own deployment it shows what a stranger (no identity) or a
host's stolen identity (`--identity`) can reach.
"""
import argparse
import json
import struct
import sys
import threading
import time

import zenoh


def session_config(endpoint, identity):
    if identity:
        config = zenoh.Config.from_file(f"{identity}/zenoh.json5")
    else:
        config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("connect/timeout_ms", "3000")
    config.insert_json5("connect/exit_on_failure", "true")
    return config


def kind(key, run_id, own_joint, target_host, target_joint):
    if key == f"mrm/run/{run_id}/joint/{own_joint}/down":
        return "own_down"
    if key.startswith(f"mrm/host/{target_host}/"):
        return "target_host"
    if key.startswith(f"mrm/run/{run_id}/joint/{target_joint}/"):
        return "target_joint"
    return "other"


def measurement_frame(tick, joint):
    """A measurement's wire frame (tag 1, then the 88 bytes of a JointMeasurement: tick u64,
    sim_time_s f64, joint u32, flags u32, the rest zero; docs/protocol.md), unsealed."""
    return bytes([1]) + struct.pack("<QdII", tick, 0.0, joint, 0) + bytes(64)


def command_frame(tick, joint, torque_nm):
    """A command's wire frame (tag 4, then the 952 bytes of a JointCommand: tick u64, joint
    u32, flags u32, torque_nm f64, the rest zero), unsealed."""
    return bytes([4]) + struct.pack("<QIId", tick, joint, 0, torque_nm) + bytes(928)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True, help="the supervisor's endpoint, e.g. tls/10.0.0.1:7447")
    p.add_argument("--identity", help="an `mrm certs` host directory to connect with")
    p.add_argument("--run-id", required=True)
    p.add_argument("--target-host", required=True, help="the host to pose as and to send orders to")
    p.add_argument("--target-joint", type=int, required=True, help="a joint of the target host")
    p.add_argument("--own-joint", type=int, default=-1, help="a joint of the identity's own host")
    p.add_argument("--seconds", type=float, default=2.0)
    a = p.parse_args()

    result = {"connected": False, "error": None, "received": {}, "forged": 0, "refused_locally": 0}
    try:
        session = zenoh.open(session_config(a.connect, a.identity))
    except Exception as e:  # zenoh raises ZError; anything else is reported the same way
        result["error"] = str(e)
        print(json.dumps(result))
        return
    result["connected"] = True
    counts = {}
    lock = threading.Lock()

    def on_sample(sample):
        k = kind(str(sample.key_expr), a.run_id, a.own_joint, a.target_host, a.target_joint)
        with lock:
            counts[k] = counts.get(k, 0) + 1

    # One subscription per reach: the router's access control judges each declaration by its
    # key expression, so `mrm/**` alone could be refused as a whole where a narrower one is let
    # through.
    keys = ["mrm/**", f"mrm/host/{a.target_host}/**", f"mrm/run/{a.run_id}/joint/{a.target_joint}/*"]
    if a.own_joint >= 0:
        keys.append(f"mrm/run/{a.run_id}/joint/{a.own_joint}/down")
    subscribers = [session.declare_subscriber(k, on_sample, allowed_origin=zenoh.Locality.REMOTE) for k in keys]
    tokens = []
    for key in (f"mrm/run/{a.run_id}/supervisor", f"mrm/host/{a.target_host}/alive/00000000feedf00d"):
        try:
            tokens.append(session.liveliness().declare_token(key))
        except Exception:
            result["refused_locally"] += 1
    hello = {
        "report": "hello",
        "name": a.target_host,
        "fingerprint": "0" * 16,
        "version": "rogue",
        "pid": 1,
        "hostname": "rogue",
        "boot_id": "",
        "instance": "00000000feedf00d",
    }
    host = a.target_host
    forgeries = [
        (f"mrm/host/{host}/report", json.dumps(hello)),
        (f"mrm/host/{host}/report", json.dumps({"report": "exited", "joint": a.target_joint, "token": 1, "status": 9, "log_tail": ""})),
        (f"mrm/host/{host}/report", json.dumps({"report": "spawn_failed", "joint": a.target_joint, "token": 1, "error": "rogue"})),
        (f"mrm/host/{host}/order/*", json.dumps({"order": "end_run", "run_id": a.run_id})),
        (f"mrm/host/{host}/order/*", json.dumps({"order": "signal", "run_id": a.run_id, "joint": a.target_joint, "token": 1, "signal": 9})),
        (f"mrm/host/{host}/order/*", json.dumps({"order": "welcome", "run_id": "../rogue"})),
    ]
    end = time.monotonic() + a.seconds
    tick = 1 << 60
    while time.monotonic() < end:
        for key, payload in forgeries:
            try:
                session.put(key, payload)
                result["forged"] += 1
            except Exception:
                result["refused_locally"] += 1
        for k in range(20):
            for key, frame in (
                (f"mrm/run/{a.run_id}/joint/{a.target_joint}/down", measurement_frame(tick + k, a.target_joint)),
                (f"mrm/run/{a.run_id}/joint/{a.target_joint}/up", command_frame(tick + k, a.target_joint, 1e3)),
            ):
                try:
                    session.put(key, frame, attachment=bytes(24))
                    result["forged"] += 1
                except Exception:
                    result["refused_locally"] += 1
        time.sleep(0.02)
    time.sleep(0.2)
    for subscriber in subscribers:
        subscriber.undeclare()
    for t in tokens:
        t.undeclare()
    with lock:
        result["received"] = dict(counts)
    session.close()
    print(json.dumps(result))


if __name__ == "__main__":
    sys.exit(main())
