"""A PD controller as an mrm joint module, in Python: the same arithmetic as the Rust PD of
examples/controllers/rust_pd (a test holds both to the same ticks.bin).

tau = -kp e - kd e_dot, e = q - q_des, e_dot = qd - qd_des (motor-side torque, N m); the
velocity is the module's, or the encoder's finite difference when the module gives none.
params = { kp = ..., kd = ... } in the joint's [joint.controller], N m/rad and N m s/rad.

Run it through a configuration: examples/controllers/paper_2dof_python_pd.toml.
"""

import math

try:
    import mrm_agent
except ModuleNotFoundError:
    raise SystemExit("error: the Python package mrm_agent is not installed: pip install ./python (from the mrm repository)")


def gain(params, name):
    v = params.get(name)
    if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
        raise ValueError(f"params.{name} must be a finite number >= 0, got {v!r}")
    return float(v)


class PD:
    terms = ("e", "e_dot")
    # checkpoint() holds the whole state: a hot standby twin can run this controller.
    checkpoint_complete = True

    def __init__(self, params):
        self.kp = gain(params, "kp")
        self.kd = gain(params, "kd")
        self.previous_q = math.nan

    def step(self, obs):
        if math.isnan(obs.qd):
            qd = 0.0 if math.isnan(self.previous_q) else (obs.q - self.previous_q) / obs.dt
        else:
            qd = obs.qd
        self.previous_q = obs.q
        e = obs.q - obs.q_des
        e_dot = qd - obs.qd_des
        return -self.kp * e - self.kd * e_dot, (e, e_dot)

    def checkpoint(self):
        return (self.previous_q,)

    def restore(self, values):
        if len(values) != 1 or math.isinf(values[0]):
            raise ValueError(f"a PD checkpoint is one finite or NaN value, got {values!r}")
        self.previous_q = values[0]


if __name__ == "__main__":
    mrm_agent.serve(PD)
