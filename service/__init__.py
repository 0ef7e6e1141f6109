"""paintfarm service: the product entry points (HTTP API, CLI). Imports workers and tracer."""
