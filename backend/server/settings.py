"""The study server's one configuration object; nothing else in the server reads the environment.

Every field can be set by an ``INTERJECT_<FIELD>`` environment variable (``INTERJECT_DATABASE_URL``,
``INTERJECT_ADMIN_TOKEN``, ...) or passed explicitly (the CLI does that for its options). Unsafe
combinations fail when the settings are built, before anything listens on a socket.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
from pathlib import Path

from pydantic import AnyHttpUrl, Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

PROJECT_ROOT = Path(__file__).resolve().parents[2]
"""The checkout that holds ``study_protocols/`` and ``var/`` (the package is installed in editable mode)."""

MIN_ADMIN_TOKEN_LENGTH = 32
_WEAK_TOKENS = frozenset({"changethis", "admin", "password", "secret", "token", "interject"})


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Configuration of one study server process."""

    model_config = SettingsConfigDict(env_prefix="INTERJECT_", extra="ignore", frozen=True)

    var_dir: Path = Field(PROJECT_ROOT / "var", description="Folder for the SQLite database and the admin token.")
    database_url: str | None = Field(
        None, description="SQLAlchemy URL; default: SQLite (WAL) at <var_dir>/interject.sqlite3. PostgreSQL by URL."
    )
    admin_token: SecretStr | None = Field(
        None, description="Bearer token of the researcher API; generated into <var_dir>/admin_token when unset."
    )
    host: str = Field("127.0.0.1", description="Interface to listen on.")
    port: int = Field(8000, ge=1, le=65535, description="TCP port to listen on.")
    protocol_path: Path = Field(
        PROJECT_ROOT / "study_protocols" / "demo.yaml", description="Study protocol registered (and opened) at start."
    )
    public_url: AnyHttpUrl | None = Field(
        None, description="Base URL participants reach the server at (for printed links); default http://host:port."
    )
    allow_insecure_http: bool = Field(
        False, description="Permit a non-loopback host without an https public_url (tokens would travel in clear)."
    )
    max_body_bytes: int = Field(64 * 1024, ge=1024, le=8 * 1024 * 1024, description="Largest HTTP request body [B].")
    sqlite_busy_timeout_s: float = Field(30.0, gt=0, le=600, description="How long SQLite waits for a lock [s].")
    touch_interval_s: float = Field(
        30.0, ge=0, le=3600, description="Minimum time between two last-seen updates of one participant [s]."
    )
    model_dir: Path = Field(
        PROJECT_ROOT / "models" / "pretrained" / "driving",
        description="Folder of the driving Q-library (q_network.npz + manifest.json, sha256-checked).",
    )
    episode_workers: int = Field(0, ge=0, le=256, description="Simulation worker processes; 0: one per core.")
    episode_lease_s: float = Field(
        15.0, ge=1, le=600, description="Lease of a running episode [s]; renewed at a third of it while connected."
    )
    fast_road: bool = Field(True, description="Simulate with the exact fast road (False: stock highway-env).")
    synthetic_stream_speed: float = Field(
        1.0,
        ge=1.0,
        le=1000.0,
        description="Multiple of real time at which simulated participants' (interject bots') drives stream; "
        "people always drive in real time. Raise it to run a simulated study in less than its real duration.",
    )
    ws_max_message_bytes: int = Field(
        16 * 1024, ge=256, le=1024 * 1024, description="Largest message a browser may send on the episode socket [B]."
    )
    ws_auth_timeout_s: float = Field(10.0, gt=0, le=300, description="Time a new socket has to send its token [s].")

    @field_validator("admin_token")
    @classmethod
    def _strong_admin_token(cls, value: SecretStr | None) -> SecretStr | None:
        if value is None:
            return None
        token = value.get_secret_value()
        if token.lower() in _WEAK_TOKENS or len(token) < MIN_ADMIN_TOKEN_LENGTH:
            raise ValueError(
                f"INTERJECT_ADMIN_TOKEN must be at least {MIN_ADMIN_TOKEN_LENGTH} random characters "
                "(leave it unset to have one generated)"
            )
        return value

    @field_validator("database_url")
    @classmethod
    def _known_database(cls, value: str | None) -> str | None:
        if value is None:
            return None
        if value.startswith("postgres://"):
            value = "postgresql://" + value.removeprefix("postgres://")
        if value.startswith("postgresql://"):
            value = "postgresql+psycopg://" + value.removeprefix("postgresql://")
        if not (value.startswith("sqlite:///") or value.startswith("postgresql+psycopg://")):
            raise ValueError("database URL must start with sqlite:/// or postgresql:// (psycopg 3 driver)")
        return value

    @model_validator(mode="after")
    def _safe_exposure(self) -> Settings:
        exposed = not is_loopback(self.host)
        https = self.public_url is not None and self.public_url.scheme == "https"
        if exposed and not https and not self.allow_insecure_http:
            raise ValueError(
                f"host {self.host!r} is reachable from other machines but public_url is not https: participant "
                "and admin tokens would travel in clear. Put the server behind TLS and set INTERJECT_PUBLIC_URL, "
                "or set INTERJECT_ALLOW_INSECURE_HTTP=true for a trusted network."
            )
        return self

    @property
    def resolved_database_url(self) -> str:
        """The database URL actually used (the SQLite default under ``var_dir`` when none is set)."""
        if self.database_url is not None:
            return self.database_url
        return f"sqlite:///{(self.var_dir / 'interject.sqlite3').resolve()}"

    @property
    def base_url(self) -> str:
        """Where browsers reach this server, without a trailing slash."""
        if self.public_url is not None:
            return str(self.public_url).rstrip("/")
        return f"http://{self.host}:{self.port}"

    @property
    def admin_token_file(self) -> Path:
        """Where a generated admin token is kept so that restarts keep it."""
        return self.var_dir / "admin_token"

    def ensure_admin_token(self) -> tuple[str, bool]:
        """The admin token and whether it was generated just now (so the caller prints it once).

        A configured token wins; otherwise the token in ``admin_token_file`` is used, or a new one is
        written there with owner-only permissions.
        """
        if self.admin_token is not None:
            return self.admin_token.get_secret_value(), False
        path = self.admin_token_file
        if path.exists():
            token = path.read_text(encoding="utf-8").strip()
            if len(token) < MIN_ADMIN_TOKEN_LENGTH:
                raise ValueError(f"{path} holds a token shorter than {MIN_ADMIN_TOKEN_LENGTH} characters; delete it")
            return token, False
        path.parent.mkdir(parents=True, exist_ok=True)
        token = secrets.token_urlsafe(32)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(token + "\n")
        return token, True
