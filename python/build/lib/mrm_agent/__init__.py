"""mrm_agent: a Python class becomes a joint module of an mrm run.

```python
import mrm_agent

class PD:
    terms = ("e", "e_dot")              # the values logged every tick, by name
    def __init__(self, params):         # the joint's [joint.controller] params table, a dict
        self.kp, self.kd = params["kp"], params["kd"]
    def step(self, obs):                # one control period: obs.q, obs.qd, obs.q_des, ...
        e = obs.q - obs.q_des
        e_dot = obs.qd - obs.qd_des
        return -self.kp * e - self.kd * e_dot, (e, e_dot)

if __name__ == "__main__":
    mrm_agent.serve(PD)
```

The configuration names the file (`[joint.controller] command = ["python3", "pd.py"]`, paths
relative to the config file) and its `params`; `mrm run` starts it as that joint's module.
See docs/controllers.md of the mrm repository.
"""

from .agent import Observation, held, serve
from .messages import MAX_CHECKPOINT, MAX_TERMS, PROTOCOL_FINGERPRINT

__all__ = ["serve", "held", "Observation", "PROTOCOL_FINGERPRINT", "MAX_TERMS", "MAX_CHECKPOINT"]
__version__ = "0.1.0"
