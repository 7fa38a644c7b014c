"""gcs.review."""
