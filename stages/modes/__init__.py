"""Mode stages: discover failure modes with DBSCAN, key them, and attach corrective actions."""
