"""The messages a joint module exchanges with the plant, byte for byte as the Rust side
(`protocol/src/messages.rs`, docs/protocol.md): `#[repr(C)]`, 8-byte aligned, little-endian.

The protocol fingerprint below is the one of the Rust build these layouts were written for;
`mrm` refuses a module that declares another one, and the module refuses a spec written by
another build. A test of the repository (`tests/controllers.rs`) holds it equal to
`joint-agent --protocol-fingerprint`.
"""

import ctypes

#: `mrm_protocol::PROTOCOL_FINGERPRINT` of the layouts below, 16 hex digits.
PROTOCOL_FINGERPRINT = "a7ea2d5062d686c5"

#: `mrm_protocol::MAX_TERMS`: values a command carries for the declared terms.
MAX_TERMS = 48
#: `mrm_protocol::MAX_CHECKPOINT`: values a checkpoint holds.
MAX_CHECKPOINT = 64

#: `JointMeasurement.flags`: the module reports a velocity.
MEASUREMENT_HAS_VELOCITY = 1
#: `JointCommand.flags`: the module is ready (tick = 2**64 - 1).
COMMAND_READY = 1
#: `JointCommand.flags`: the module resumed from a checkpoint.
COMMAND_WARM_START = 2
#: `JointCommand.flags`: the measurement was refused (the torque is NaN).
COMMAND_BAD_MEASUREMENT = 4
#: `JointRestore.flags`: restore the checkpoint.
RESTORE_WARM = 1
#: `JointRestore.flags`, with RESTORE_WARM: a realtime run brings a hot standby twin back in
#: step with its partner's checkpoint, even after the module has stepped.
RESTORE_RESYNC = 2
#: `RunControl.command`: stop.
CONTROL_SHUTDOWN = 1

READY_TICK = 2**64 - 1


class JointMeasurement(ctypes.Structure):
    """mrm.JointMeasurement.v2 (88 bytes): the plant's sample of one joint's sensors."""

    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("sim_time_s", ctypes.c_double),
        ("joint", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("encoder_position_rad", ctypes.c_double),
        ("velocity_rad_s", ctypes.c_double),
        ("torque_sensor_nm", ctypes.c_double),
        ("plant_publish_ns", ctypes.c_uint64),
        ("tick_scheduled_ns", ctypes.c_uint64),
        ("reference_position_rad", ctypes.c_double),
        ("reference_velocity_rad_s", ctypes.c_double),
        ("reference_acceleration_rad_s2", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrm.JointMeasurement.v2"


class JointCommand(ctypes.Structure):
    """mrm.JointCommand.v2 (952 bytes): the module's torque, term values and checkpoint."""

    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("joint", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("torque_nm", ctypes.c_double),
        ("plant_publish_ns", ctypes.c_uint64),
        ("agent_receive_ns", ctypes.c_uint64),
        ("agent_send_ns", ctypes.c_uint64),
        ("term_count", ctypes.c_uint32),
        ("checkpoint_len", ctypes.c_uint32),
        ("terms", ctypes.c_double * MAX_TERMS),
        ("checkpoint", ctypes.c_double * MAX_CHECKPOINT),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrm.JointCommand.v2"


class JointRestore(ctypes.Structure):
    """mrm.JointRestore.v2 (544 bytes): sent to a (re)started module before its first sample."""

    _fields_ = [
        ("tick", ctypes.c_uint64),
        ("joint", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("checkpoint_tick", ctypes.c_uint64),
        ("checkpoint_len", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("checkpoint", ctypes.c_double * MAX_CHECKPOINT),
    ]

    @staticmethod
    def type_name() -> str:
        return "mrm.JointRestore.v2"


class RunControl(ctypes.Structure):
    """mrm.RunControl.v1 (16 bytes): the supervisor's control messages."""

    _fields_ = [("seq", ctypes.c_uint64), ("command", ctypes.c_uint32), ("joint", ctypes.c_int32)]

    @staticmethod
    def type_name() -> str:
        return "mrm.RunControl.v1"


def _check_sizes() -> None:
    expected = {JointMeasurement: 88, JointCommand: 952, JointRestore: 544, RunControl: 16}
    for t, size in expected.items():
        if ctypes.sizeof(t) != size or ctypes.alignment(t) != 8:
            raise RuntimeError(f"{t.type_name()}: {ctypes.sizeof(t)} bytes, align {ctypes.alignment(t)}; the protocol has {size}, align 8")


_check_sizes()
