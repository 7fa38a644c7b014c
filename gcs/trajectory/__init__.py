"""gcs.trajectory."""
