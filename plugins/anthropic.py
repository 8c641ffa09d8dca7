"""``anthropic``: Anthropic's Messages API with base64 image blocks."""

from __future__ import annotations

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.annotate.vlm import ChatProvider, Turn, b64
from uad_lite.errors import ProviderError

API_VERSION = "2023-06-01"


class AnthropicProvider(ChatProvider):
    """Anthropic Messages API."""

    name = "anthropic"
    default_model = "claude-sonnet-4-5"
    default_base_url = "https://api.anthropic.com"
    api_key_env = "ANTHROPIC_API_KEY"

    def headers(self) -> dict:
        return {"x-api-key": self.api_key, "anthropic-version": API_VERSION}

    def complete(self, system: str, turns: list[Turn]) -> str:
        messages = []
        for turn in turns:
            content = [{"type": "image", "source": {"type": "base64", "media_type": "image/png", "data": b64(i)}}
                       for i in turn.images] + [{"type": "text", "text": turn.text}]
            messages.append({"role": turn.role, "content": content})
        body = self.post(f"{self.base_url}/v1/messages",
                         {"model": self.model, "max_tokens": self.max_tokens, "temperature": self.temperature,
                          "system": system, "messages": messages})
        if body.get("type") == "error":
            raise ProviderError(f"{self.name}: {body.get('error', {}).get('message', body)}")
        if body.get("stop_reason") == "refusal":
            raise ProviderError(f"{self.name} refused to answer")
        blocks = body.get("content")
        if not isinstance(blocks, list):
            raise ProviderError(f"{self.name} answered without content blocks")
        text = "".join(b.get("text", "") for b in blocks if isinstance(b, dict) and b.get("type") == "text")
        if not text.strip():
            raise ProviderError(f"{self.name} answered with no text (stop_reason {body.get('stop_reason')!r})")
        return text


@hookimpl
def uad_lite_vlm_providers():
    return [AnthropicProvider]
