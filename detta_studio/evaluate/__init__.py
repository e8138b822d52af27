"""Evaluation against ground truth: tracking (CLEAR MOT, HOTA, IDF1), keypoints (PCKh, PCO), free-flight tables."""
