"""What the commands run, composed of the sides: the offline closed loop (``offline``), calibrate's
dry run (``dry_run``) and flight (``calibrate``), the SITL mission as two processes (``sitl``), the
service's flags (``service``).

Import rule (tests/unit/test_dependencies.py, docs/architecture.md): missions may import service,
sim_bridge, the shared modules, tools' log library and identify, never a command, the CLI or a
tool that runs missions (campaign, robustness, reports); service, sim_bridge and the shared modules
never import missions (commands, tools and tests do).
"""
