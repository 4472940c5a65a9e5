"""Feature lines (paper 5.3): polylines from predicted seam/boundary points, files, classical baselines."""
