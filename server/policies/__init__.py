"""policies of the service."""
