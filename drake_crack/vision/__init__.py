"""Visual crack segmentation: synthetic data, DeepLabV3+ training and the segmenter system."""
