"""The simulated AUV's true parameters: eq. (1) with the ``plant`` section's vessel keys.

The dynamics themselves are :func:`auvftc.service.core.model.accel` (the controller's own
equations), stepped by sim_bridge/kernel.py.
"""

from __future__ import annotations

from auvftc.schema import PlantConfig
from auvftc.service.core.model import VesselModel


def plant_model(cfg: PlantConfig) -> VesselModel:
    """True plant parameters: the vessel keys scaled by the perturbation factors."""
    return VesselModel.from_config(cfg, cfg.mass_factor, cfg.damping_factor)
