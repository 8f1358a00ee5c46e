"""Command implementations that compose the service, the plant and the tools."""
