"""gcs.link."""
