"""``openai``: the Chat Completions API with image inputs (OpenAI, or any OpenAI-compatible server:
vLLM, Ollama's /v1, LM Studio; set ``base_url``, e.g. ``http://localhost:8000/v1``)."""

from __future__ import annotations

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.annotate.vlm import ChatProvider, Turn, b64
from uad_lite.errors import ProviderError


class OpenAIProvider(ChatProvider):
    """OpenAI Chat Completions (or any OpenAI-compatible server via base_url)."""

    name = "openai"
    default_model = "gpt-4o"
    default_base_url = "https://api.openai.com/v1"
    api_key_env = "OPENAI_API_KEY"

    def headers(self) -> dict:
        return {"Authorization": f"Bearer {self.api_key}"} if self.api_key else {}

    def complete(self, system: str, turns: list[Turn]) -> str:
        messages = [{"role": "system", "content": system}]
        for turn in turns:
            if turn.images:
                content = [{"type": "image_url", "image_url": {"url": f"data:image/png;base64,{b64(i)}"}}
                           for i in turn.images] + [{"type": "text", "text": turn.text}]
            else:
                content = turn.text
            messages.append({"role": turn.role, "content": content})
        body = self.post(f"{self.base_url}/chat/completions",
                         {"model": self.model, "messages": messages, "temperature": self.temperature,
                          "max_tokens": self.max_tokens})
        try:
            message = body["choices"][0]["message"]
        except (KeyError, IndexError, TypeError):
            raise ProviderError(f"{self.name} answered without choices[0].message") from None
        if message.get("refusal"):
            raise ProviderError(f"{self.name} refused: {message['refusal']}")
        content = message.get("content")
        if isinstance(content, list):   # some compatible servers return content parts
            content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
        if not isinstance(content, str) or not content.strip():
            raise ProviderError(f"{self.name} answered with empty content "
                                f"(finish_reason {body['choices'][0].get('finish_reason')!r})")
        return content


@hookimpl
def uad_lite_vlm_providers():
    return [OpenAIProvider]
