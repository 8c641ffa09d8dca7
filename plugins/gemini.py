"""``gemini``: Google's Gemini ``generateContent`` API with inline image data."""

from __future__ import annotations

from uad_lite.annotate.hookspecs import hookimpl
from uad_lite.annotate.vlm import ChatProvider, Turn, b64
from uad_lite.errors import ProviderError


class GeminiProvider(ChatProvider):
    """Google Gemini generateContent API."""

    name = "gemini"
    default_model = "gemini-2.5-flash"
    default_base_url = "https://generativelanguage.googleapis.com"
    api_key_env = "GEMINI_API_KEY"

    def headers(self) -> dict:
        return {"x-goog-api-key": self.api_key} if self.api_key else {}

    def complete(self, system: str, turns: list[Turn]) -> str:
        contents = []
        for turn in turns:
            parts = [{"inlineData": {"mimeType": "image/png", "data": b64(i)}} for i in turn.images]
            contents.append({"role": "model" if turn.role == "assistant" else "user",
                             "parts": parts + [{"text": turn.text}]})
        body = self.post(f"{self.base_url}/v1beta/models/{self.model}:generateContent",
                         {"systemInstruction": {"parts": [{"text": system}]}, "contents": contents,
                          "generationConfig": {"temperature": self.temperature, "maxOutputTokens": self.max_tokens}})
        blocked = (body.get("promptFeedback") or {}).get("blockReason")
        if blocked:
            raise ProviderError(f"{self.name} refused the prompt ({blocked})")
        try:
            candidate = body["candidates"][0]
        except (KeyError, IndexError, TypeError):
            raise ProviderError(f"{self.name} answered without candidates") from None
        parts = (candidate.get("content") or {}).get("parts") or []
        text = "".join(p.get("text", "") for p in parts if isinstance(p, dict))
        if not text.strip():
            raise ProviderError(f"{self.name} answered with no text (finishReason {candidate.get('finishReason')!r})")
        return text


@hookimpl
def uad_lite_vlm_providers():
    return [GeminiProvider]
