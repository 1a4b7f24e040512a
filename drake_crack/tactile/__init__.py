"""Tactile perception: GelSight images, tactile segmentation, false-positive rejection, reconstruction."""
