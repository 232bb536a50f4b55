"""sweeps of the service."""
