"""The study server's one configuration object; nothing else in the server reads the environment.

Every field can be set by an ``INTERJECT_<FIELD>`` environment variable (``INTERJECT_DATABASE_URL``,
``INTERJECT_ADMIN_TOKEN``, ...) or passed explicitly (the CLI does that for its options). Unsafe
combinations fail when the settings are built, before anything listens on a socket.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
import stat
from functools import lru_cache
from pathlib import Path

from limits import RateLimitItem, parse_many
from pydantic import AnyHttpUrl, Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from zxcvbn import zxcvbn

PROJECT_ROOT = Path(__file__).resolve().parents[2]
"""The checkout that holds ``study_protocols/`` and ``var/`` (the package is installed in editable mode)."""

MIN_ADMIN_TOKEN_LENGTH = 32
MIN_ADMIN_TOKEN_GUESSES_LOG10 = 24
"""zxcvbn's estimate of the guesses an attacker needs, as a power of ten (10^24 is about 2^80): a random token
of 32 characters or more is far above it, repetitions, sequences and words are far below."""
_ZXCVBN_MAX_LENGTH = 100  # zxcvbn's matching grows quickly with the length; a longer token is judged by its start
_GENERATE_HINT = "python -c 'import secrets; print(secrets.token_urlsafe(32))'"


@lru_cache(maxsize=16)
def token_weakness(token: str) -> str | None:
    """Why ``token`` is too weak to guard the researcher API, or None when it is strong enough."""
    if len(token) < MIN_ADMIN_TOKEN_LENGTH:
        return f"shorter than {MIN_ADMIN_TOKEN_LENGTH} characters"
    guesses = float(zxcvbn(token[:_ZXCVBN_MAX_LENGTH])["guesses_log10"])
    if guesses < MIN_ADMIN_TOKEN_GUESSES_LOG10:
        return f"guessable (about 10^{guesses:.0f} guesses; repeated characters, sequences or words)"
    return None


def loose_mode(path: Path) -> str | None:
    """The permissions of ``path`` as octal text when its group or others may use it, else None."""
    mode = stat.S_IMODE(path.stat().st_mode)
    return f"{mode:o}" if mode & 0o077 else None


def _rate_limits(value: str) -> str:
    try:
        parse_many(value)
    except ValueError as exc:
        raise ValueError(f"{value!r} is not a rate limit such as '10/minute;100/hour'") from exc
    return value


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
    replay_concurrency: int = Field(
        2,
        ge=1,
        le=16,
        description="Stored drives the dashboard may re-simulate at once (each in its own process); one more "
        "replay request is refused with 429 until one finishes.",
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
    request_header_timeout_s: float = Field(
        10.0, gt=0, le=300, description="Time a client has to send a request's line and headers [s] (then 408)."
    )
    request_body_timeout_s: float = Field(
        30.0, gt=0, le=600, description="Time a client has to send a request's whole body [s] (then 408)."
    )
    rate_limit_entries: str = Field(
        "20/minute;200/hour",
        description="New participants one client address may create (limits' syntax, ';' between windows); "
        "then 429. Resumptions and synthetic links do not count.",
    )
    rate_limit_failed_auth: str = Field(
        "30/minute",
        description="Failed authentications (unknown participant, admin or link token) per client address; "
        "past it every authentication from that address gets 429 until the window has room.",
    )
    rate_limit_events: str = Field(
        "300/minute", description="Client events one participant may send (HTTP and WebSocket together); then 429."
    )
    rate_limit_screening: str = Field(
        "60/minute;300/hour",
        description="Connection-check requests (pings and downloads) one participant may make; then 429. A check "
        "takes six.",
    )
    max_events_per_participant: int = Field(
        5000, ge=100, le=1_000_000, description="Client events stored per participant at most; later ones get 429."
    )
    session_takeover_after_s: float = Field(
        120.0,
        ge=0,
        le=86400,
        description="A re-entry (same link code or Prolific id) without the browser's current token is refused "
        "while the participant was active this recently or drives [s]; with the token it always resumes.",
    )
    forwarded_allow_ips: str = Field(
        "127.0.0.1",
        description="Proxies trusted to name the client in X-Forwarded-For / X-Forwarded-Proto (comma-separated "
        "addresses or networks, '*' for any): the per-address limits count the real client behind them.",
    )
    api_docs: bool = Field(
        False,
        description="Serve Swagger UI at /docs. Its scripts come from a public CDN onto the dashboard's origin, so "
        "only on a loopback host (development); /openapi.json is always served.",
    )

    @field_validator("admin_token")
    @classmethod
    def _strong_admin_token(cls, value: SecretStr | None) -> SecretStr | None:
        if value is None:
            return None
        weakness = token_weakness(value.get_secret_value())
        if weakness is not None:
            raise ValueError(
                f"INTERJECT_ADMIN_TOKEN is {weakness}: use at least {MIN_ADMIN_TOKEN_LENGTH} random characters, "
                f"e.g. {_GENERATE_HINT} (or leave it unset to have one generated)"
            )
        return value

    @field_validator("rate_limit_entries", "rate_limit_failed_auth", "rate_limit_events", "rate_limit_screening")
    @classmethod
    def _parsable_rate_limits(cls, value: str) -> str:
        return _rate_limits(value)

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
        if exposed and self.api_docs:
            raise ValueError(
                "api_docs loads Swagger UI from a public CDN onto the dashboard's origin: only on a loopback host"
            )
        return self

    def rate_limits(self, field: str) -> list[RateLimitItem]:
        """The parsed windows of one ``rate_limit_*`` field."""
        return parse_many(getattr(self, field))

    @property
    def serves_https(self) -> bool:
        """Browsers reach the server over https (it sits behind TLS): HSTS is sent."""
        return self.public_url is not None and self.public_url.scheme == "https"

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
        """The admin token and whether it was generated just now (so the caller shows it once).

        A configured token wins; otherwise the token in ``admin_token_file`` is used, or a new one is
        written there with owner-only permissions. A kept file that others may read, or that holds a weak
        token, is refused (ValueError): the token guards every participant's data.
        """
        if self.admin_token is not None:
            return self.admin_token.get_secret_value(), False
        path = self.admin_token_file
        if path.exists():
            mode = loose_mode(path)
            if mode is not None:
                raise ValueError(f"{path} may be read by other users (mode {mode}): run chmod 600 {path}")
            token = path.read_text(encoding="utf-8").strip()
            weakness = token_weakness(token)
            if weakness is not None:
                raise ValueError(f"{path} holds a token that is {weakness}; delete it to have a new one generated")
            return token, False
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        token = secrets.token_urlsafe(32)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(token + "\n")
        return token, True
