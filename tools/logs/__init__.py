"""MCAP logs offline: reading (logread, runseries), repair, export, plots and `auvftc log` (logtool)."""
