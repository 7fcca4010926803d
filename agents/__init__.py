"""Controllers and learned agents on top of ``hydro_env``: the paper's C1-C5, C2, a PID, and SAC."""
