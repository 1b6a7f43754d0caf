"""Metrics against ground truth: transfer errors, misclassification, ROC, GQ."""
