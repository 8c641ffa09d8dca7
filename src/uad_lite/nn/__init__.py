"""Torch modules for training and export: DINOv2 backbones, the FiLM head, sentence encoders.

Importing this package needs the ``torch`` extra; the runtime never imports it.
"""
