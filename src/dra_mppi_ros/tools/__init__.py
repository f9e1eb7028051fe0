"""Developer tooling that must run with the bare system interpreter (stdlib only)."""
