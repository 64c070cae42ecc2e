"""tog_synergy: see the package README section in the repository README."""
