"""Contact planning: where to touch, from the visual crack mask and the depth image."""
