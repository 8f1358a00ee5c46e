"""Offline inspection of MCAP logs (``auvftc log ...``)."""
