"""Software-in-the-loop AUV: the paper's plant, sensors, and a MAVLink endpoint."""
