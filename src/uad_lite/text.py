"""Text encoders the runtime uses to embed instructions: a bundled ONNX sentence encoder, or OpenAI's API."""

from __future__ import annotations

import os
from typing import Protocol, Sequence

import numpy as np

from .errors import BundleError, ConfigError, InstructionError, ProviderError

# The longest instruction taken, in characters: far above any text encoder's token limit (256 tokens), and
# a bound on what a caller can make the encoder and its cache hold (one long "word" is a single token).
MAX_INSTRUCTION_CHARS = 2000


def check_instruction(text) -> str:
    """Return `text` stripped, or raise :class:`InstructionError` unless it is a non-empty string of text
    (no lone surrogates, which is what undecodable bytes on a command line become)."""
    if not isinstance(text, str):
        raise InstructionError(f"an instruction must be a string, got {type(text).__name__}")
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as e:
        raise InstructionError(f"the instruction is not text: it holds {text[e.start:e.end]!r} at character "
                               f"{e.start} (bytes that are not UTF-8?)") from None
    stripped = text.strip()
    if not stripped:
        raise InstructionError("the instruction is empty or whitespace only")
    if len(stripped) > MAX_INSTRUCTION_CHARS:
        raise InstructionError(f"the instruction has {len(stripped):,} characters, above the limit of "
                               f"{MAX_INSTRUCTION_CHARS:,}; shorten it")
    return stripped


class TextEncoder(Protocol):
    dim: int

    def encode(self, texts: Sequence[str]) -> np.ndarray:
        """(len(texts), dim) float32 embeddings."""


class OnnxTextEncoder:
    """A sentence encoder exported to ONNX (token ids -> pooled, L2-normalised embedding) + its tokenizer
    (a ``tokenizers.Tokenizer``). An instruction longer than `max_length` tokens is refused with
    :class:`InstructionError`, not cut."""

    def __init__(self, session, tokenizer, dim: int, max_length: int):
        self.session = session
        self.dim = dim
        self.max_length = max_length
        self.tokenizer = tokenizer
        self.tokenizer.enable_truncation(max_length=max_length)
        self.tokenizer.enable_padding(pad_id=self.tokenizer.token_to_id("[PAD]") or 0)

    def encode(self, texts: Sequence[str]) -> np.ndarray:
        batch = self.tokenizer.encode_batch(list(texts))
        for text, encoding in zip(texts, batch):
            if encoding.overflowing:
                raise InstructionError(f"the instruction {text[:40]!r}... is longer than the text encoder's "
                                       f"{self.max_length} tokens; shorten it")
        ids = np.asarray([e.ids for e in batch], np.int64)
        mask = np.asarray([e.attention_mask for e in batch], np.int64)
        (emb,) = self.session.run(None, {"input_ids": ids, "attention_mask": mask})
        return emb.astype(np.float32, copy=False)


class OpenAIEmbeddings:
    """OpenAI's embeddings endpoint (or any server speaking its wire format), as the paper used.

    The key comes from `api_key` or ``$OPENAI_API_KEY``; `base_url` from the argument or
    ``$OPENAI_BASE_URL`` (default ``https://api.openai.com/v1``).
    """

    def __init__(self, model: str = "text-embedding-3-large", dimensions: int | None = 1024,
                 base_url: str | None = None, api_key: str | None = None, timeout: float = 30.0,
                 retries: int = 4, backoff: float = 1.0):
        self.model = model
        self.dimensions = dimensions
        self.dim = dimensions or 3072
        self.base_url = (base_url or os.environ.get("OPENAI_BASE_URL") or "https://api.openai.com/v1").rstrip("/")
        self.api_key = api_key if api_key is not None else os.environ.get("OPENAI_API_KEY")
        self.timeout, self.retries, self.backoff = timeout, retries, backoff

    def encode(self, texts: Sequence[str]) -> np.ndarray:
        from .http import post_json

        if not self.api_key:
            raise ConfigError("OpenAI embeddings need an API key: set OPENAI_API_KEY")
        payload = {"model": self.model, "input": list(texts), "encoding_format": "float"}
        if self.dimensions:
            payload["dimensions"] = self.dimensions
        body = post_json(f"{self.base_url}/embeddings", payload,
                         headers={"Authorization": f"Bearer {self.api_key}"}, timeout=self.timeout,
                         retries=self.retries, backoff=self.backoff, service="OpenAI embeddings")
        try:
            rows = sorted(body["data"], key=lambda r: r["index"])
            emb = np.asarray([r["embedding"] for r in rows], np.float32)
        except (KeyError, TypeError, ValueError) as e:
            raise ProviderError(f"OpenAI embeddings answer is malformed: {e!r}") from None
        if emb.shape != (len(texts), self.dim):
            raise ProviderError(f"OpenAI embeddings answer has shape {emb.shape}, expected {(len(texts), self.dim)}")
        if not np.isfinite(emb).all():
            raise ProviderError("OpenAI embeddings answer holds NaN or infinite numbers")
        return emb / np.maximum(np.linalg.norm(emb, axis=1, keepdims=True), 1e-12)


def text_encoder_from_manifest(bundle, make_session) -> TextEncoder:
    """Build the text encoder a bundle's manifest names; `make_session(name)` opens one of its ONNX graphs."""
    spec = bundle.manifest["text_encoder"]
    kind = spec.get("kind")
    if kind == "onnx":
        return OnnxTextEncoder(make_session(spec["file"]), _tokenizer(bundle, spec["tokenizer"]), dim=spec["dim"],
                               max_length=spec.get("max_length", 256))
    if kind == "openai":
        return OpenAIEmbeddings(model=spec["model"], dimensions=spec.get("dimensions"))  # the user's server, never the bundle's
    raise BundleError(f"bundle {bundle.path} names an unknown text encoder kind {kind!r}")


def _tokenizer(bundle, name: str):
    """The bundle's ``tokenizers`` tokenizer, read through its hash check."""
    from tokenizers import Tokenizer

    data = bundle.read(name)
    try:
        return Tokenizer.from_str(data.decode("utf-8"))
    except Exception as e:  # UnicodeDecodeError, or the bare Exception tokenizers raises for JSON it cannot read
        raise BundleError(f"bundle {bundle.path}: {name} is not a tokenizer: {e}") from None


def check_instructions(texts) -> list[str]:
    """Validate a list of instructions (see :func:`check_instruction`)."""
    if isinstance(texts, str) or not isinstance(texts, (list, tuple)):
        raise InstructionError(f"expected a string or a list of strings, got {type(texts).__name__}")
    if not texts:
        raise InstructionError("the list of instructions is empty")
    return [check_instruction(t) for t in texts]
