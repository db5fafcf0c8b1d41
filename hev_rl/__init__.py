"""hev-rl: reinforcement-learning energy management for hybrid vehicles on a re-coded FASTSim loop.

    from hev_rl import simulate, load_cycle
    result = simulate("prius", "wltp_c3")          # FASTSim's rule-based control
    result.total_kwh, result.final_soc, result.trace("soc")
"""

from hev_rl import env as _env
from hev_rl.sim.cycle import Cycle, load_cycle
from hev_rl.simulate import simulate

_env.register()  # gymnasium.make("hev_rl/PowerSplit-v0")

__all__ = ["Cycle", "load_cycle", "simulate"]
__version__ = "0.1.0"
