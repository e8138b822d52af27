"""Evaluation against ground truth: tracking (CLEAR MOT, HOTA, IDF1), analysis runs, free-flight tables (the
per-attribute accumulators and IoU matching are :mod:`detta_studio.metrics`)."""
