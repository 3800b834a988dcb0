"""The joint-module loop: declare, join the run's services, answer every measurement.

It does what the Rust agent core does (`joint-agent/src/agent/`), in the same order, so that a
controller gives the same commands whichever language it is written in: a measurement from
another joint, not newer than the last one handled or with a non-finite field is refused (NaN
torque, `COMMAND_BAD_MEASUREMENT`); `dt` is the time since the previous step (several periods
after a stall or a restart); a planned `corrupt` fault rewrites the command after the step; a
warm restore resumes the controller from the checkpoint the plant kept.
"""

import ctypes
import json
import math
import os
import platform
import signal
import sys
import time
import traceback

import iceoryx2 as iox2

from . import messages as msg

DECLARE_ENV = "MRM_AGENT_DECLARE"
PARAMS_ENV = "MRM_AGENT_PARAMS"
SPEC_ENV = "MRM_AGENT_SPEC"


def held(name):
    """A term held through fallback ticks (the last applied command's value) instead of NaN."""
    return {"name": name, "held": True}


class Observation:
    """What the module knows at a tick (the Rust `LocalInput`). SI units, motor-side torque.

    t: time, s; dt: time since the previous step, s; period: the control period T, s;
    q: encoder position, rad; qd: the module's velocity, rad/s (nan if it reports none);
    tau_s: torque-sensor reading, N m (link side); q_des, qd_des, qdd_des: this joint's
    reference; joint: the joint index; tick: the tick number.
    """

    __slots__ = ("t", "dt", "period", "q", "qd", "tau_s", "q_des", "qd_des", "qdd_des", "joint", "tick")

    def __init__(self):
        for k in self.__slots__:
            setattr(self, k, 0.0)

    def __repr__(self):
        return "Observation(" + ", ".join(f"{k}={getattr(self, k)!r}" for k in self.__slots__) + ")"


def _declarations(controller):
    out = []
    for t in getattr(controller, "terms", ()):
        if isinstance(t, str):
            out.append({"name": t, "held": False})
        elif isinstance(t, dict) and "name" in t:
            out.append({"name": str(t["name"]), "held": bool(t.get("held", False))})
        else:
            raise TypeError(f"terms: {t!r} is neither a name nor mrm_agent.held(name)")
    return out


def _params_from_env():
    text = os.environ.get(PARAMS_ENV)
    return json.loads(text) if text else {}


def _declare(cls):
    controller = cls(_params_from_env())
    declaration = {
        "protocol_fingerprint": msg.PROTOCOL_FINGERPRINT,
        "terms": _declarations(controller),
        # A hot standby twin needs checkpoint() to hold the whole state (restore(values)
        # resumes the controller exactly): the controller says so with checkpoint_complete.
        "checkpoint": bool(getattr(controller, "checkpoint_complete", False)),
        "build": f"mrm_agent 0.1.0 (Python {platform.python_version()}) {os.path.abspath(sys.argv[0])}",
    }
    print(json.dumps(declaration), flush=True)


def serve(cls):
    """Runs `cls` as this program's joint module and exits (never returns).

    `cls(params)` builds the controller from the joint's `params` table (a dict). It has
    `terms` (a sequence of names or `held(name)`), `step(obs)` returning the motor torque
    (N m, motor side) or `(torque, term_values)`, and optionally `checkpoint()` (a sequence of
    at most 64 floats) and `restore(values)` for warm restarts; `checkpoint_complete = True`
    says that they capture the whole state (a hot standby twin needs it). Exit codes: 0 after a shutdown,
    1 after an exception in the controller (its traceback in the joint's log), 2 for a bad
    start (no spec, another protocol build, bad params).
    """
    if os.environ.get(DECLARE_ENV) == "1":
        _declare(cls)
        sys.exit(0)
    path = os.environ.get(SPEC_ENV)
    if not path:
        sys.exit(
            "error: this program is a joint module of an mrm run: name it in a configuration "
            "(`[joint.controller] command = [...]`) and start the run with `mrm run` (MRM_AGENT_SPEC is not set)"
        )
    with open(path) as f:
        spec = json.load(f)
    theirs = spec.get("protocol_fingerprint", "")
    if theirs and theirs != msg.PROTOCOL_FINGERPRINT:
        print(
            f"error: mrm_agent speaks protocol {msg.PROTOCOL_FINGERPRINT} and the run's supervisor "
            f"{theirs}: reinstall it from the same mrm sources (pip install ./python)",
            file=sys.stderr,
        )
        sys.exit(2)
    controller = cls(spec.get("controller_params") or {})
    sys.exit(_Agent(spec, controller).run())


class _Ports:
    """The joint's services, opened once the plant has created them."""

    def __init__(self, spec):
        iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
        config = iox2.config.global_config()
        config.global_cfg.prefix = iox2.FileName.new(f"mrm{spec['run_id']}_")
        j = spec["joint"]
        # The module slot: "a" (the joint's only module without a hot standby) or "b" (its twin).
        slot_b = spec.get("module_slot", "a") == "b"
        name = f"agent-{j}b" if slot_b else f"agent-{j}"
        self.node = iox2.NodeBuilder.new().name(iox2.NodeName.new(name)).config(config).create(iox2.ServiceType.Ipc)
        own = f"mrm/joint/{j}/b" if slot_b else f"mrm/joint/{j}"
        deadline = time.monotonic() + float(spec.get("startup_timeout_s", 10.0))
        self._keep = []
        self.measurements = self._pubsub(f"mrm/joint/{j}/measurement", msg.JointMeasurement, deadline).subscriber_builder().create()
        self.restores = self._pubsub(f"{own}/restore", msg.JointRestore, deadline).subscriber_builder().create()
        self.controls = self._pubsub("mrm/run/control", msg.RunControl, deadline).subscriber_builder().create()
        self.wake = self._event(f"mrm/joint/{j}/wake", deadline).listener_builder().create()
        self.commands = self._pubsub(f"{own}/command", msg.JointCommand, deadline).publisher_builder().create()
        self.plant_wake = self._event("mrm/plant/wake", deadline).notifier_builder().create()
        self.event_id = iox2.EventId.new(j)

    def _open(self, name, open_it, deadline):
        while True:
            try:
                service = open_it(self.node.service_builder(iox2.ServiceName.new(name)))
                self._keep.append(service)
                return service
            except Exception as e:  # the service does not exist yet
                if time.monotonic() > deadline:
                    raise RuntimeError(f"service {name} of the run did not appear within the start-up timeout: {e!r}") from e
                time.sleep(0.005)

    def _pubsub(self, name, t, deadline):
        return self._open(name, lambda b: b.publish_subscribe(t).open(), deadline)

    def _event(self, name, deadline):
        return self._open(name, lambda b: b.event().open(), deadline)

    def send(self, command):
        self.commands.send_copy(command)
        self.plant_wake.notify_with_custom_event_id(self.event_id)

    def shutdown_requested(self, j):
        stop = False
        while True:
            s = self.controls.receive()
            if s is None:
                return stop
            c = s.payload().contents
            if c.command == msg.CONTROL_SHUTDOWN and (c.joint < 0 or c.joint == j):
                stop = True


def _apply_rt(spec, joint):
    """The run's real-time requests for agents (`runtime.rt`: CPU affinity, SCHED_FIFO,
    locked memory), as the Rust agent applies them; what the kernel refuses is a warning."""
    rt = spec.get("rt") or {}
    refused = []
    cpus = rt.get("agent_cpus") or []
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except OSError as e:
            refused.append(f"CPU affinity {cpus}: {e}")
    prio = rt.get("fifo_priority")
    if prio:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(prio)))
        except OSError as e:
            refused.append(f"SCHED_FIFO priority {prio}: {e}")
    if rt.get("lock_memory"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.mlockall(3) != 0:  # MCL_CURRENT | MCL_FUTURE
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
        except OSError as e:
            refused.append(f"locked memory: {e}")
    for r in refused:
        print(f"warning: agent {joint}: real-time request refused: {r}", file=sys.stderr, flush=True)


def _latest(subscriber, t):
    last = None
    while True:
        s = subscriber.receive()
        if s is None:
            return last
        last = t.from_buffer_copy(s.payload().contents)


_CORRUPT = {"nan", "inf", "absurd", "stale_tick", "wrong_joint"}


class _Agent:
    def __init__(self, spec, controller):
        self.spec = spec
        self.controller = controller
        self.joint = int(spec["joint"])
        self.period = float(spec["control_period_s"])
        self.stamps = bool(spec.get("timestamps", True))
        self.term_count = min(len(_declarations(controller)), msg.MAX_TERMS)
        self.last_tick = None
        self.faults = [f for f in spec.get("faults", []) if f.get("kind") == "corrupt" and f.get("joint") == self.joint]
        for f in self.faults:
            if f.get("value") not in _CORRUPT:
                raise ValueError(f"spec: corrupt fault value {f.get('value')!r}")
        self.has_checkpoint = callable(getattr(controller, "checkpoint", None))
        self.obs = Observation()
        self.obs.period = self.period
        self.obs.joint = self.joint
        self.command = msg.JointCommand()
        self.stop = False
        # The wait strategy of the run (`runtime.wait`): poll with sched_yield for `spin_us`
        # (spin_then_block) or up to the 100 ms timeout (yield) before blocking on the wake event.
        wait = spec.get("wait", "block")
        self.spin_s = {"spin_then_block": float(spec.get("spin_us", 0)) * 1e-6, "yield": 0.1}.get(wait, 0.0)

    def _spin(self, subscriber):
        deadline = time.perf_counter() + self.spin_s
        while time.perf_counter() < deadline and not self.stop:
            os.sched_yield()
            if subscriber.has_samples():
                return True
        return False

    def run(self):
        for s in (signal.SIGTERM, signal.SIGINT):
            signal.signal(s, self._on_signal)
        _apply_rt(self.spec, self.joint)
        ports = _Ports(self.spec)
        ports.send(msg.JointCommand(tick=msg.READY_TICK, joint=self.joint, flags=msg.COMMAND_READY))
        print(f"agent {self.joint}: ready (mrm_agent, Python {platform.python_version()})", file=sys.stderr, flush=True)
        warm = False
        handled = 0
        timeout = iox2.Duration.from_millis(100)
        # A hot standby joint's module waits for the plant's restore before its first step.
        restored = not self.spec.get("await_restore", False)
        while not self.stop:
            r = _latest(ports.restores, msg.JointRestore)
            if r is not None:
                warm = self._restore(r) or warm
                restored = True
            m = _latest(ports.measurements, msg.JointMeasurement)
            if m is not None and not restored:
                m = None
            if m is None:
                if self.spin_s > 0.0 and self._spin(ports.measurements):
                    continue
                if not ports.wake.timed_wait(timeout) and ports.shutdown_requested(self.joint):
                    return 0
                continue
            receive_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC) if self.stamps else 0
            try:
                cmd = self._respond(m, receive_ns)
            except Exception:
                traceback.print_exc()
                print(f"error: agent {self.joint}: the controller raised at tick {m.tick}; the module exits", file=sys.stderr, flush=True)
                return 1
            if warm:
                cmd.flags |= msg.COMMAND_WARM_START
            cmd.agent_send_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC) if self.stamps else 0
            ports.send(cmd)
            handled += 1
            if handled % 256 == 0 and ports.shutdown_requested(self.joint):
                return 0
        return 0

    def _on_signal(self, signum, frame):
        self.stop = True

    def _restore(self, r):
        if not r.flags & msg.RESTORE_WARM:
            return False
        resync = bool(r.flags & msg.RESTORE_RESYNC) and self.spec.get("await_restore", False)
        if self.last_tick is not None and not resync:
            # A checkpoint comes before a (re)started module's first measurement, never later,
            # but for a hot standby's resynchronisation (a module of a joint with a standby).
            print(f"warning: agent {self.joint}: a restore after the first step refused", file=sys.stderr, flush=True)
            return False
        values = list(r.checkpoint[: min(r.checkpoint_len, msg.MAX_CHECKPOINT)])
        restore = getattr(self.controller, "restore", None)
        if restore is None:
            ok = not values  # like the Rust default: only an empty checkpoint
        else:
            try:
                ok = restore(values) is not False
            except Exception as e:
                print(f"warning: agent {self.joint}: checkpoint refused, starting cold: {e!r}", file=sys.stderr, flush=True)
                ok = False
        if ok:
            self.last_tick = r.checkpoint_tick
        return ok

    def _valid(self, m):
        if m.joint != self.joint or (self.last_tick is not None and m.tick <= self.last_tick):
            return False
        if m.flags & msg.MEASUREMENT_HAS_VELOCITY and not math.isfinite(m.velocity_rad_s):
            return False
        return all(
            math.isfinite(v)
            for v in (m.sim_time_s, m.encoder_position_rad, m.torque_sensor_nm, m.reference_position_rad, m.reference_velocity_rad_s, m.reference_acceleration_rad_s2)
        )

    def _respond(self, m, receive_ns):
        cmd = self.command
        cmd.tick = m.tick
        cmd.joint = self.joint
        cmd.flags = 0
        cmd.plant_publish_ns = m.plant_publish_ns
        cmd.agent_receive_ns = receive_ns
        cmd.term_count = self.term_count
        if not self._valid(m):
            cmd.flags = msg.COMMAND_BAD_MEASUREMENT
            cmd.torque_nm = math.nan
            ctypes.memset(ctypes.addressof(cmd.terms), 0, ctypes.sizeof(cmd.terms))
            self._write_checkpoint(cmd)
            return cmd
        dt = self.period if self.last_tick is None else (m.tick - self.last_tick) * self.period
        self.last_tick = m.tick
        o = self.obs
        o.tick = m.tick
        o.t = m.sim_time_s
        o.dt = dt
        o.q = m.encoder_position_rad
        o.qd = m.velocity_rad_s if m.flags & msg.MEASUREMENT_HAS_VELOCITY else math.nan
        o.tau_s = m.torque_sensor_nm
        o.q_des = m.reference_position_rad
        o.qd_des = m.reference_velocity_rad_s
        o.qdd_des = m.reference_acceleration_rad_s2
        out = self.controller.step(o)
        if isinstance(out, tuple):
            torque, values = out
            n = len(values)
            if n > msg.MAX_TERMS:
                raise ValueError(f"step returned {n} term values; at most {msg.MAX_TERMS} are carried")
            cmd.term_count = n  # a count other than the declared one is refused by the plant
            for k in range(n):
                cmd.terms[k] = values[k]
        else:
            torque = out
        cmd.torque_nm = float(torque)
        self._write_checkpoint(cmd)
        self._corrupt(cmd)
        return cmd

    def _write_checkpoint(self, cmd):
        if not self.has_checkpoint:
            cmd.checkpoint_len = 0
            return
        values = self.controller.checkpoint()
        n = min(len(values), msg.MAX_CHECKPOINT)
        for k in range(n):
            cmd.checkpoint[k] = values[k]
        cmd.checkpoint_len = n

    def _corrupt(self, cmd):
        for f in self.faults:
            if f["start_tick"] <= cmd.tick < f["end_tick"]:
                v = f["value"]
                if v == "nan":
                    cmd.torque_nm = math.nan
                elif v == "inf":
                    cmd.torque_nm = math.inf
                elif v == "absurd":
                    cmd.torque_nm = 1.0e6
                elif v == "stale_tick":
                    cmd.tick = max(cmd.tick - 5, 0)
                elif v == "wrong_joint":
                    cmd.joint += 1
