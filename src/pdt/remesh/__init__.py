"""Remeshing (paper 5.1): keypoints predicted by PDT, snapped to the input's features, locked in a
constrained QEM within a fidelity bound (`app`), and the classical baselines (`baselines`)."""
