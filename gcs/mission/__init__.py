"""gcs.mission."""
