"""View selectors: which rendered view the VLM sees.

- ``coverage`` (default): the view that shows the most regions, then the most object pixels; needs
  no weights, and a VLM can only name regions it can see.
- ``clip``: the paper's choice, the view most similar to "a photo of a {category}" under CLIP. Needs
  local weights: a Hugging Face CLIP folder (`model=PATH`, or ``$UAD_LITE_CLIP``) read with
  transformers, or with ``backend="open_clip"`` an open_clip architecture name (`model`) and a local
  checkpoint file (`pretrained=PATH`).
"""

from __future__ import annotations

import os

import numpy as np

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.errors import ConfigError, WeightsError


class CoverageSelector:
    """The view showing the most regions, then the most object pixels."""

    name = "coverage"

    def __init__(self, min_fraction: float = 0.005):
        self.min_fraction = float(min_fraction)

    def rank(self, views, labels: list[np.ndarray], category: str) -> list[int]:
        scores = []
        for i, lab in enumerate(labels):
            fg = lab >= 0
            counts = np.bincount(lab[fg], minlength=1) if fg.any() else np.zeros(1)
            shown = int((counts >= self.min_fraction * max(fg.sum(), 1)).sum()) if fg.any() else 0
            scores.append((shown, int(fg.sum()), -i))
        return [-s[2] for s in sorted(scores, reverse=True)]


class ClipSelector:
    """The view most similar to "a photo of a {category}" under local CLIP weights."""

    name = "clip"

    def __init__(self, model: str | None = None, backend: str = "transformers", pretrained: str | None = None,
                 prompt: str = "a photo of a {category}"):
        self.backend, self.prompt = backend, prompt
        self.model_ref = model or os.environ.get("UAD_LITE_CLIP")
        self.pretrained = pretrained
        if backend not in ("transformers", "open_clip"):
            raise ConfigError(f"clip: backend must be transformers or open_clip, got {backend!r}")
        if backend == "transformers" and not (self.model_ref and os.path.isdir(self.model_ref)):
            raise WeightsError("clip: needs a local CLIP folder (model=PATH or $UAD_LITE_CLIP); "
                               "no CLIP weights can be downloaded here")
        if backend == "open_clip" and not (self.pretrained and os.path.isfile(self.pretrained)):
            raise WeightsError("clip: backend open_clip needs pretrained=PATH to a local checkpoint")
        self._encode = None

    def _load(self):
        if self.backend == "transformers":
            import torch
            from transformers import CLIPModel, CLIPProcessor

            model = CLIPModel.from_pretrained(self.model_ref).eval()
            processor = CLIPProcessor.from_pretrained(self.model_ref)

            def encode(images, text):
                with torch.no_grad():
                    inputs = processor(text=[text], images=list(images), return_tensors="pt", padding=True)
                    out = model(**inputs)
                return out.image_embeds.numpy(), out.text_embeds.numpy()
        else:
            import open_clip
            import torch
            from PIL import Image

            model, _, preprocess = open_clip.create_model_and_transforms(self.model_ref or "ViT-B-32",
                                                                         pretrained=self.pretrained)
            tokenizer = open_clip.get_tokenizer(self.model_ref or "ViT-B-32")

            def encode(images, text):
                with torch.no_grad():
                    pixels = torch.stack([preprocess(Image.fromarray(i)) for i in images])
                    return model.encode_image(pixels).numpy(), model.encode_text(tokenizer([text])).numpy()
        return encode

    def rank(self, views, labels: list[np.ndarray], category: str) -> list[int]:
        if self._encode is None:
            self._encode = self._load()
        image_emb, text_emb = self._encode(views.rgb, self.prompt.format(category=category))
        image_emb = image_emb / np.linalg.norm(image_emb, axis=1, keepdims=True)
        text_emb = text_emb / np.linalg.norm(text_emb, axis=1, keepdims=True)
        similarity = image_emb @ text_emb[0]
        return [int(i) for i in np.argsort(-similarity, kind="stable")]


@hookimpl
def uad_lite_view_selectors():
    return [CoverageSelector, ClipSelector]
