from pdt.evaluation.metrics import keypoint_recovery

__all__ = ["keypoint_recovery"]
