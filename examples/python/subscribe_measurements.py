"""Subscribe to one joint's live measurements of a running `mrm run`, from Python.

Usage:
    python3 subscribe_measurements.py RUN_DIR [--joint I] [--count N]

RUN_DIR is the run directory (`mrm run ... --out RUN_DIR`); the run's identity is read from
RUN_DIR/spec/plant.json. Needs the iceoryx2 Python bindings of the same version as the project
(`pip install iceoryx2==0.10.0`). Byte layout: docs/protocol.md.
"""

import argparse
import ctypes
import json
import pathlib
import sys

import iceoryx2 as iox2


class JointMeasurement(ctypes.Structure):
    """mrm.JointMeasurement.v2: 88 bytes, 8-byte aligned, little-endian (docs/protocol.md)."""

    _fields_ = [
        ("tick", ctypes.c_uint64),  # offset 0
        ("sim_time_s", ctypes.c_double),  # 8
        ("joint", ctypes.c_uint32),  # 16
        ("flags", ctypes.c_uint32),  # 20: bit 0 = velocity valid
        ("encoder_position_rad", ctypes.c_double),  # 24
        ("velocity_rad_s", ctypes.c_double),  # 32 (NaN if the module reports none)
        ("torque_sensor_nm", ctypes.c_double),  # 40 (link side)
        ("plant_publish_ns", ctypes.c_uint64),  # 48 (CLOCK_MONOTONIC)
        ("tick_scheduled_ns", ctypes.c_uint64),  # 56
        ("reference_position_rad", ctypes.c_double),  # 64: this joint's reference x_d
        ("reference_velocity_rad_s", ctypes.c_double),  # 72
        ("reference_acceleration_rad_s2", ctypes.c_double),  # 80
    ]

    @staticmethod
    def type_name() -> str:
        """The iceoryx2 type name the Rust side registers (versioned)."""
        return "mrm.JointMeasurement.v2"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--joint", type=int, default=0)
    parser.add_argument("--count", type=int, default=0, help="exit after N samples (0: until Ctrl-C)")
    args = parser.parse_args()

    run_id = json.loads((args.run_dir / "spec" / "plant.json").read_text())["run_id"]
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.global_config()
    # Every run's resources carry the prefix mrm<run id>_ (docs/protocol.md).
    config.global_cfg.prefix = iox2.FileName.new(f"mrm{run_id}_")
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new(f"mrm/joint/{args.joint}/measurement"))
        .publish_subscribe(JointMeasurement)
        .open()
    )
    subscriber = service.subscriber_builder().create()
    received = 0
    try:
        while args.count == 0 or received < args.count:
            node.wait(iox2.Duration.from_millis(1))
            while True:
                sample = subscriber.receive()
                if sample is None:
                    break
                m = sample.payload().contents
                received += 1
                print(
                    f"tick {m.tick} t={m.sim_time_s:.3f} s joint {m.joint}: "
                    f"q={m.encoder_position_rad:+.6f} rad qd={m.velocity_rad_s:+.6f} rad/s "
                    f"tau_s={m.torque_sensor_nm:+.4f} N m",
                    flush=True,
                )
    except iox2.NodeWaitFailure:
        pass
    return 0 if received > 0 or args.count == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
