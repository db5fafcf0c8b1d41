"""Physical constants and fixed model tables, as FASTSim 2.1.5 defines them (fastsim/parameters.py).

They are data of the model, not tunables: our loop is validated against FASTSim with exactly
these values, so they live here once rather than in `conf/`.
"""

import numpy as np

MPH_PER_MPS = 2.2369  # FASTSim's (rounded) conversion; used in its speed thresholds
M_PER_MI = 1609.00
AIR_DENSITY_KG_PER_M3 = 1.2
GRAVITY_MPS2 = 9.81
KWH_PER_GGE = 33.7
S_PER_H = 3600.0

# Regenerative-braking fraction vs speed: max_regen / (1 + A * exp(-B * (mph + 1)))
REGEN_A = 500.0
REGEN_B = 0.99

# Engine efficiency maps by type, at the fractions of rated power in FC_PWR_OUT_PERC.
FC_PWR_OUT_PERC = np.array([0, 0.005, 0.015, 0.04, 0.06, 0.10, 0.14, 0.20, 0.40, 0.60, 0.80, 1.00])
FC_EFF_MAPS = {
    "SI": np.array([0.10, 0.12, 0.16, 0.22, 0.28, 0.33, 0.35, 0.36, 0.35, 0.34, 0.32, 0.30]),
    "Atkinson": np.array([0.10, 0.12, 0.28, 0.35, 0.375, 0.39, 0.40, 0.40, 0.38, 0.37, 0.36, 0.35]),
    "Diesel": np.array([0.10, 0.14, 0.20, 0.26, 0.32, 0.39, 0.41, 0.42, 0.41, 0.38, 0.36, 0.34]),
    "H2FC": np.array([0.10, 0.30, 0.36, 0.45, 0.50, 0.56, 0.58, 0.60, 0.58, 0.57, 0.55, 0.54]),
    "HD_Diesel": np.array([0.10, 0.14, 0.20, 0.26, 0.32, 0.39, 0.41, 0.42, 0.41, 0.38, 0.36, 0.34]),
}
# The finer grid on which engine efficiency is looked up (fractions of rated power).
FC_PERC_OUT_ARRAY = (
    np.r_[np.arange(0, 3.0, 0.1), np.arange(3.0, 7.0, 0.5), np.arange(7.0, 60.0, 1.0),
          np.arange(60.0, 105.0, 5.0)] / 100
)

# Motor efficiency: a blend of a small-motor and a large-motor curve by rated power.
MC_PWR_OUT_PERC = np.array([0.00, 0.02, 0.04, 0.06, 0.08, 0.10, 0.20, 0.40, 0.60, 0.80, 1.00])
MC_LARGE_BASELINE_EFF = np.array([0.83, 0.85, 0.87, 0.89, 0.90, 0.91, 0.93, 0.94, 0.94, 0.93, 0.92])
MC_SMALL_BASELINE_EFF = np.array([0.12, 0.16, 0.21, 0.29, 0.35, 0.42, 0.75, 0.92, 0.93, 0.93, 0.92])
MC_MODERN_MAX_EFF = 0.95
MC_SMALL_MOTOR_KW = 7.5
MC_LARGE_MOTOR_KW = 75.0
MC_PERC_OUT_ARRAY = np.linspace(0, 1, 101)

# Kinetic energy held for regeneration: that of the vehicle at 27 m/s.
MAX_REGEN_SPEED_MPS = 27.0
