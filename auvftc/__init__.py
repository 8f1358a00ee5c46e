"""auvftc: observer-based adaptive NN finite-time tracking control for AUVs.

The code lives in three trees that install under this one import name:
``auvftc.service`` (companion daemon and pure control core), ``auvftc.sim_bridge`` (plant and
SITL endpoint) and ``auvftc.tools`` (offline MCAP log tools).
"""

__version__ = "0.1.0"
