"""What the commands run, composed of the sides: the offline closed loop (``offline``), calibrate's
dry run (``dry_run``) and flight (``calibrate``), the SITL mission as two processes (``sitl``), the
service's flags (``service``).

Import rule (tests/unit/test_dependencies.py): missions may import service, sim_bridge, tools and
the shared modules, never a command or the CLI; service, sim_bridge and the shared modules never
import missions (commands, tools and tests do).
"""
