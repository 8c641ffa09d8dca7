"""Credentials kept out of everything uad-lite writes: summaries, failure records, metadata, messages.

Options whose name says they are secret (``api_key``, ``token`` ...) are left out; in text, the
``user:password@`` of a URL, secret query parameters (``?key=...``) and ``Bearer`` tokens are replaced by
``***``.
"""

from __future__ import annotations

import re

SECRET_WORDS = ("key", "token", "secret", "password", "signature")
_USERINFO = re.compile(r"(?<=://)[^/\s@]+@")
_BEARER = re.compile(r"(?<=Bearer )[^\s'\",]+", re.IGNORECASE)
_SECRET_QUERY = re.compile(r"([?&][^=&#\s]*(?:" + "|".join(SECRET_WORDS) + r")[^=&#\s]*=)[^&#\s]+", re.IGNORECASE)


def redact(text: str) -> str:
    """`text` with the credentials of any URL in it replaced by ``***``."""
    return _BEARER.sub("***", _SECRET_QUERY.sub(r"\1***", _USERINFO.sub("***@", text)))


def is_secret(name: str) -> bool:
    """Whether an option called `name` holds a secret."""
    return any(word in name.lower() for word in SECRET_WORDS)


def public_options(options: dict) -> dict:
    """`options` fit to be written down: secret ones left out, credentials in text values redacted."""
    return {k: redact(v) if isinstance(v, str) else v for k, v in options.items() if not is_secret(k)}
