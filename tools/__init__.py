"""The offline tools, one package per job: logs (reading, repairing, exporting, plotting MCAP
logs; `auvftc log`), identify, campaign (and tune), robustness (faults, chaos, fault-effect),
reports (bench, paper, the configuration reference); metrics is the one metrics module."""
