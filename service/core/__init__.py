"""Pure control maths (numpy only): no I/O, no asyncio, no MAVLink, no clocks."""
