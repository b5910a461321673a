"""The pipeline's plumbing: stage set-up and MLflow tracking, the job pools (local or Dask), the
lanes that run tasks side by side, timings, atomic file writes, params profiles and overlays."""
