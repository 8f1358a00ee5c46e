"""``auvftc calibrate``'s pure pieces, which the service flies: the manoeuvre plan (``plan``), the
rate estimates from successive poses (``estimators``) and the pilot that flies the plan in place of
the TrackingPilot (``manoeuvres``). The dry run and the flight are in ``auvftc.missions``."""
