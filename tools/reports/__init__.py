"""Generated reports: performance figures (`auvftc bench`), the paper reproduction (`auvftc paper`) and
the configuration reference (docs/configuration.md)."""
