"""Where jobs run and where their results are kept, from ``INTERJECT_*`` environment variables.

The compute layer sits below the server and cannot read its :class:`backend.server.settings.Settings`; it
reads its own fields the same way (pydantic-settings, the same prefix, the same ``INTERJECT_VAR_DIR``).
The CLI builds a :class:`Compute` from its options and these settings; library code takes a ``Compute``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

PROJECT_ROOT = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Compute:
    """How :func:`backend.compute.run_jobs` runs a list of jobs.

    :param workers: local worker processes (0: one per core; 1: in this process). Unused on a cluster.
    :param scheduler: address of a Dask distributed scheduler (``tcp://host:8786``); None runs locally.
    :param cache_dir: folder of finished jobs' results, so that a rerun computes only the missing ones;
        None keeps nothing (the default of library calls and tests).
    """

    workers: int = 0
    scheduler: str | None = None
    cache_dir: Path | None = None


class ComputeSettings(BaseSettings):
    """``INTERJECT_SCHEDULER``, ``INTERJECT_JOB_CACHE_DIR`` and ``INTERJECT_VAR_DIR``."""

    model_config = SettingsConfigDict(env_prefix="INTERJECT_", extra="ignore", frozen=True)

    var_dir: Path = Field(PROJECT_ROOT / "var", description="The project's folder of generated files.")
    scheduler: str | None = Field(
        None, description="Dask scheduler address the CLI's jobs run on (tcp://host:port); unset: local processes."
    )
    job_cache_dir: Path | None = Field(None, description="Folder of cached job results; default <var_dir>/jobs.")

    @property
    def cache_dir(self) -> Path:
        return self.job_cache_dir or self.var_dir / "jobs"

    def compute(self, workers: int = 0, scheduler: str | None = None, cache: bool = True) -> Compute:
        """A :class:`Compute` from a command's options, falling back on these settings."""
        return Compute(
            workers=workers, scheduler=scheduler or self.scheduler, cache_dir=self.cache_dir if cache else None
        )
