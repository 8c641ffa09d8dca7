"""What a VLM provider gets and returns, and the shared machinery of chat-API providers.

A provider answers a :class:`RegionRequest` with ``{instruction: colour name}``. Chat APIs subclass
:class:`ChatProvider` and implement :meth:`ChatProvider.complete` (one HTTP call: a system prompt and a
list of :class:`Turn` -> the reply text); the base class builds the prompts (the paper's, by default),
parses the reply after ``ANSWER: `` with ``ast.literal_eval``, checks every colour against the colours
in the overlay, re-asks with the reason when the answer is unusable (up to `max_asks` times), and keeps
every reply in an on-disk cache keyed by provider, server, model, prompts and image hashes.
"""

from __future__ import annotations

import ast
import base64
import hashlib
import io
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image

from ..atomic import write_json
from ..errors import ConfigError, ProviderError
from . import prompts
from .assets import Asset


@dataclass
class RegionRequest:
    """One object's candidate regions, as a provider sees them."""

    asset: Asset
    category: str
    image: np.ndarray                 # H x W x 3 uint8, the selected view
    overlay: np.ndarray               # H x W x 3 uint8, the same view coloured by region
    colours: list[str]                # colour name of region 0, 1, ...
    parts: list[str] = field(default_factory=list)   # named parts of the asset ([] when not split)
    point_parts: np.ndarray | None = None            # part index of each point
    point_regions: np.ndarray | None = None          # region index of each point
    fresh: bool = False               # the object failed before: ask anew, do not replay cached replies


@dataclass(frozen=True)
class Turn:
    """One message of a conversation: role ``user`` or ``assistant``, text, PNG images (bytes)."""

    role: str
    text: str
    images: tuple[bytes, ...] = ()


MAX_INSTRUCTIONS = 16          # instructions kept from one answer (each costs a map per view)
MAX_INSTRUCTION_CHARS = 300    # a region description and its task; far below the text encoder's 256 tokens


class AnswerError(ValueError):
    """A reply that cannot be used (no ``ANSWER:``, not a dict, colours not in the list)."""


def png_bytes(rgb: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG")
    return buf.getvalue()


def b64(data: bytes) -> str:
    return base64.b64encode(data).decode("ascii")


def parse_answer(text: str, colours: list[str]) -> tuple[dict[str, str], list[str]]:
    """({instruction: colour}, problems) from a reply; raises :class:`AnswerError` if nothing is usable.

    Colours are matched case-insensitively to `colours`; pairs naming another colour, instructions longer
    than `MAX_INSTRUCTION_CHARS` and pairs beyond the first `MAX_INSTRUCTIONS` are dropped and reported
    in `problems`.
    """
    if not isinstance(text, str) or "ANSWER:" not in text:
        raise AnswerError('the reply has no "ANSWER: " followed by a dict')
    body = text.rsplit("ANSWER:", 1)[1].strip()
    body = re.sub(r"^```[a-zA-Z]*\s*|\s*```\s*$", "", body)
    start, end = body.find("{"), body.rfind("}")
    if start < 0 or end < start:
        raise AnswerError("no dict after \"ANSWER: \"")
    try:
        value = ast.literal_eval(body[start:end + 1])
    except (ValueError, SyntaxError, MemoryError, RecursionError) as e:
        raise AnswerError(f"the dict after \"ANSWER: \" does not parse with ast.literal_eval ({type(e).__name__})") from None
    if not isinstance(value, dict) or not value:
        raise AnswerError("the answer is not a non-empty dict")
    by_lower = {c.lower(): c for c in colours}
    answer, problems = {}, []
    for key, colour in value.items():
        if not isinstance(key, str) or not key.strip() or not isinstance(colour, str):
            problems.append(f"{key!r}: {colour!r} is not a string pair")
            continue
        name = by_lower.get(colour.strip().lower())
        if name is None:
            problems.append(f"{colour!r} is not one of the colours {list(colours)}")
            continue
        if len(key) > MAX_INSTRUCTION_CHARS:
            problems.append(f"{key[:40]!r}... is longer than {MAX_INSTRUCTION_CHARS} characters")
            continue
        if len(answer) == MAX_INSTRUCTIONS:
            problems.append(f"the answer has more than {MAX_INSTRUCTIONS} pairs; the first {MAX_INSTRUCTIONS} are kept")
            break
        answer[" ".join(key.split())] = name
    if not answer:
        raise AnswerError("; ".join(problems) or "the answer names no region")
    return answer, problems


class ResponseCache:
    """Replies on disk, one JSON file per key, written atomically (safe across processes)."""

    def __init__(self, folder: str | os.PathLike):
        self.folder = Path(folder)

    def _path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str) -> str | None:
        try:
            return json.loads(self._path(key).read_text())["reply"]
        except (OSError, ValueError, KeyError):
            return None

    def put(self, key: str, reply: str, meta: dict) -> None:
        write_json(self._path(key), {"reply": reply, **meta}, indent=None)


def default_cache_dir() -> Path:
    from ..bundle import home

    return home() / "vlm-cache"


class ChatProvider:
    """Base of providers that talk to a chat API with image inputs.

    Options (all keyword): `model`, `api_key` (default from the provider's environment variable),
    `base_url`, `timeout` (s), `retries` and `backoff` (HTTP retries on 429/5xx/timeouts, see
    :func:`uad_lite.http.post_json`), `max_asks` (asks per object, re-asking on unusable answers),
    `temperature`, `max_tokens`, `cache` (folder, or ``"off"``), `system_prompt`, `user_prompt`.
    """

    name = "chat"
    default_model = ""
    default_base_url = ""
    api_key_env = ""

    def __init__(self, model: str | None = None, api_key: str | None = None, base_url: str | None = None,
                 timeout: float = 60.0, retries: int = 4, backoff: float = 1.0, max_asks: int = 3,
                 temperature: float = 0.0, max_tokens: int = 1024, cache: str | None = None,
                 system_prompt: str | None = None, user_prompt: str | None = None):
        self.model = model or self.default_model
        self.base_url = (base_url or self.default_base_url).rstrip("/")
        self.api_key = api_key if api_key is not None else os.environ.get(self.api_key_env, "")
        self.timeout, self.retries, self.backoff = float(timeout), int(retries), float(backoff)
        self.max_asks, self.temperature, self.max_tokens = int(max_asks), float(temperature), int(max_tokens)
        self.system_prompt = system_prompt or prompts.SYSTEM_PROMPT
        self.user_prompt = user_prompt or prompts.USER_PROMPT
        self.cache = None if cache == "off" else ResponseCache(cache or default_cache_dir())
        if not self.model:
            raise ConfigError(f"{self.name}: no model given")
        if self.max_asks < 1:
            raise ConfigError(f"{self.name}: max_asks must be at least 1")
        if self.api_key_env and not self.api_key and self.base_url == self.default_base_url.rstrip("/"):
            raise ConfigError(f"{self.name}: set {self.api_key_env} (or pass api_key=...)")
        self.last_usage: dict = {"asks": 0, "cached": 0}

    # -- what a subclass implements ---------------------------------------------------------------
    def complete(self, system: str, turns: list[Turn]) -> str:
        """Send one conversation, return the reply text (raise ProviderError on refusal/HTTP errors)."""
        raise NotImplementedError

    # -- shared -----------------------------------------------------------------------------------
    def headers(self) -> dict:
        return {}

    def post(self, url: str, payload: dict) -> dict:
        from ..http import post_json

        return post_json(url, payload, headers=self.headers(), timeout=self.timeout, retries=self.retries,
                         backoff=self.backoff, service=self.name)

    def cache_key(self, system: str, turns: list[Turn]) -> str:
        blob = json.dumps({"provider": self.name, "base_url": self.base_url, "model": self.model, "system": system,
                           "turns": [[t.role, t.text, [hashlib.sha256(i).hexdigest() for i in t.images]]
                                     for t in turns]}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    def ask(self, system: str, turns: list[Turn], fresh: bool = False) -> str:
        """`complete`, through the cache (read unless `fresh`; every reply is written)."""
        key = self.cache_key(system, turns)
        if self.cache is not None and not fresh:
            hit = self.cache.get(key)
            if hit is not None:
                self.last_usage["cached"] += 1
                return hit
        reply = self.complete(system, turns)
        self.last_usage["asks"] += 1
        if not isinstance(reply, str):
            raise ProviderError(f"{self.name} returned no text")
        if self.cache is not None:
            self.cache.put(key, reply, {"provider": self.name, "model": self.model})
        return reply

    def propose(self, request: RegionRequest) -> dict[str, str]:
        """Ask for instructions and their regions; re-ask on unusable answers up to `max_asks` times."""
        self.last_usage = {"asks": 0, "cached": 0}
        images = (png_bytes(request.image), png_bytes(request.overlay))
        turns = [Turn("user", prompts.user_prompt(request.colours, request.category, self.user_prompt), images)]
        for attempt in range(self.max_asks):
            reply = self.ask(self.system_prompt, turns, fresh=request.fresh)
            try:
                answer, problems = parse_answer(reply, request.colours)
            except AnswerError as e:
                reason = str(e)
            else:
                if not problems or attempt == self.max_asks - 1:
                    return answer
                reason = "; ".join(problems)
            turns = turns + [Turn("assistant", reply), Turn("user", prompts.reask_prompt(reason, request.colours))]
        raise ProviderError(f"{self.name} gave no usable answer in {self.max_asks} asks: {reason}")

    def skip_reason(self, asset: Asset, parts: list[str]) -> str | None:
        return None
