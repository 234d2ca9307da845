"""Exporters of a Scene for inspection: USD (usd-core) and a quick preview image."""
