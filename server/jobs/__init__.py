"""Training jobs: submission, listing, progress, cancellation, metrics."""
