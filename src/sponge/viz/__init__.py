"""Pictures (PNG) of clouds, contact maps and plans."""
