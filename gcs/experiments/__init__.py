"""gcs.experiments."""
