"""``ollama``: a VLM provider for Ollama's native chat API (``POST /api/chat``), as a plugin.

It is the smallest complete provider: a :class:`~uad_lite.annotate.vlm.ChatProvider` subclass that
turns the conversation into Ollama's JSON and the reply back into text. Prompts, parsing, colour
checks, re-asking, retries and the response cache all come from the base class.

    uad-lite annotate --vlm ollama --vlm-option model=llava:13b --source robosuite --out data/
"""

from __future__ import annotations

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.annotate.vlm import ChatProvider, Turn, b64
from uad_lite.errors import ProviderError


class OllamaProvider(ChatProvider):
    """Ollama /api/chat (local models with image input: llava, qwen2.5vl, gemma3 ...)."""

    name = "ollama"
    default_model = "llava"
    default_base_url = "http://localhost:11434"
    api_key_env = ""            # a local server: no key

    def complete(self, system: str, turns: list[Turn]) -> str:
        messages = [{"role": "system", "content": system}]
        for turn in turns:
            message = {"role": turn.role, "content": turn.text}
            if turn.images:
                message["images"] = [b64(i) for i in turn.images]
            messages.append(message)
        body = self.post(f"{self.base_url}/api/chat",
                         {"model": self.model, "messages": messages, "stream": False,
                          "options": {"temperature": self.temperature, "num_predict": self.max_tokens}})
        if "error" in body:
            raise ProviderError(f"{self.name}: {body['error']}")
        content = (body.get("message") or {}).get("content")
        if not isinstance(content, str) or not content.strip():
            raise ProviderError(f"{self.name} answered with no message content")
        return content


@hookimpl
def uad_lite_vlm_providers():
    return [OllamaProvider]
