"""Companion service: MAVLink link, control loop, recorder; the pure maths is in ``core``."""
