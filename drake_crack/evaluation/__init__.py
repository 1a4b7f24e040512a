"""Evaluation: metrics against the ground truth, baselines, the inspection run and its report."""
