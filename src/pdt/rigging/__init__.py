"""Rigging: joints predicted by PDT, assembled into a skeleton with skin weights (paper 5.2)."""
