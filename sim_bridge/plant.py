"""The simulated AUV's true parameters: eq. (1) with the ``plant`` section's vessel keys.

The dynamics themselves are :func:`auvftc.service.core.model.accel` (the controller's own
equations), stepped by sim_bridge/kernel.py; with ``dof: 4`` the heave equation of
:func:`auvftc.sim_bridge.kernel.heave_accel` too.
"""

from __future__ import annotations

from auvftc.schema import PlantConfig, Vessel
from auvftc.service.core.model import VesselModel


def plant_model(cfg: PlantConfig) -> VesselModel:
    """True plant parameters: the vessel keys scaled by the perturbation factors."""
    return VesselModel.from_config(cfg, cfg.mass_factor, cfg.damping_factor)


def heave_parameters(v: Vessel, mass_factor: float | None = None, damping_factor: float | None = None
                     ) -> tuple[float, float, float, float]:
    """(mz, Zw, Zww, buoyancy_n) of a 4-DOF vessel, inertia and damping scaled by the factors (a
    plant's own, by default); the buoyancy is not scaled."""
    mf = getattr(v, "mass_factor", 1.0) if mass_factor is None else mass_factor
    df = getattr(v, "damping_factor", 1.0) if damping_factor is None else damping_factor
    return float(v.mz) * mf, float(v.Zw) * df, float(v.Zww) * df, float(v.buoyancy_n)
