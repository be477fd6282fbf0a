"""Controllers with the policy interface ``predict(obs, deterministic=True)``.

:mod:`auvpf.control.pid` holds the classical LOS + PID baseline;
:mod:`auvpf.control.policy` loads trained TD3/DDPG policies.
"""

from auvpf.control.pid import PidGains, PidPolicy, load_pid

__all__ = ["PidGains", "PidPolicy", "load_pid"]
