"""Bearer tokens: made once, stored hashed, looked up by their hash.

A token is ``pst_`` and 32 random bytes (URL-safe base64), printed once by
``pistonnes token add``; the database keeps its SHA-256 only (store.py says why a plain
hash is enough for random tokens). A token's name is the owner of the jobs submitted
with it; an admin token sees and acts on every job.
"""

from __future__ import annotations

import hashlib
import re
import secrets

from pistonnes.errors import ServiceError
from pistonnes.service.store import Store, TokenRow

PREFIX = "pst_"
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@-]{0,63}$")


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def check_name(name: str) -> str:
    if not NAME.match(name):
        raise ServiceError(
            f"token name {name!r}: expected 1 to 64 letters, digits or '_.@-', starting with a letter or digit"
        )
    return name


def add_token(store: Store, name: str, admin: bool = False) -> str:
    """A new token for ``name``; returns it (the only time it is seen)."""
    check_name(name)
    token = PREFIX + secrets.token_urlsafe(32)
    if not store.add_token(name, token_hash(token), admin):
        raise ServiceError(f"token name {name!r} is taken; expected a new name, or revoke the old token first")
    return token


def revoke_token(store: Store, name: str) -> None:
    if not store.revoke_token(name):
        known = ", ".join(t.name for t in store.tokens()) or "none"
        raise ServiceError(f"token name {name!r}: no such token; expected one of the names listed ({known})")


def authenticate(store: Store, header: str | None) -> TokenRow | None:
    """The token row that an ``Authorization: Bearer TOKEN`` header names, or None."""
    if not header:
        return None
    scheme, _, token = header.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        return None
    return store.token_by_hash(token_hash(token.strip()))
