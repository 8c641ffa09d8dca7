"""Training the FiLM head on frozen DINOv2 features from the annotation dataset (needs the train extra)."""
