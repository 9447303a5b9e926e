"""Secrets handed to browsers: participant tokens and one-time link codes. Only their sha256 is stored.

Tokens carry 256 random bits, so a plain sha256 (no salt, no slow hash) is enough to make a stolen
database useless for impersonation while keeping the lookup an indexed equality.
"""

from __future__ import annotations

import hashlib
import secrets


def new_token() -> str:
    """A participant's bearer token (43 URL-safe characters, 256 bits)."""
    return secrets.token_urlsafe(32)


def new_link_code() -> str:
    """A one-time link code (22 URL-safe characters, 128 bits)."""
    return secrets.token_urlsafe(16)


def new_public_id() -> str:
    """An opaque id for rows the browser or an export names (participants, episodes)."""
    return secrets.token_hex(12)


def digest(secret: str) -> str:
    """Hex sha256 under which a token or code is stored and looked up."""
    return hashlib.sha256(secret.encode("utf-8")).hexdigest()
