from pdt.evaluation.metrics import CONVENTIONS, chamfer, keypoint_recovery, mmd_cov_1nna

__all__ = ["CONVENTIONS", "chamfer", "keypoint_recovery", "mmd_cov_1nna"]
