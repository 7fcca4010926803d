"""Controllers and learned agents on top of ``hydro_env``: the paper's C1-C5, C2, a PID, and SAC.

``import agents`` registers ``HydroServoResidual-v0``: HydroServo-v0 with C1 in the loop and a
residual action (``agents.residual.make_residual_env``; keywords ``scenario``, ``channel``,
``agent_period``, ``residual_kwargs`` and any scenario override).
"""

from gymnasium.envs.registration import register, registry

if "HydroServoResidual-v0" not in registry:
    register(id="HydroServoResidual-v0", entry_point="agents.residual:make_residual_env")
