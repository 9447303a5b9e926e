"""What the runner stores per executed step: ego frames and reward features, once each, under the lease.

On SQLite and PostgreSQL: a real short episode (the development network, in this process) is stored step by
step as the runner stores it, then resumed by replay after a lost step; every step has exactly one
``step_features`` row, equal to what the env reported, and a process without the lease writes none.
"""

from __future__ import annotations

import dataclasses
import warnings

import pytest
from fastapi import FastAPI
from sqlalchemy import func, select

from backend.server.db.models import EgoFrame, Episode, StepFeatures
from backend.server.episodes import store
from backend.server.episodes.lease import LeaseLostError
from backend.server.episodes.sim import EpisodeSim
from backend.server.episodes.spec import STEP_FRAMES, FeatureRow
from backend.server.services.studies import ProtocolCache
from tests.devmodel import development_network
from tests.server.episodes.conftest import MODEL
from tests.server.episodes.offline import drive_offline

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")


def test_one_step_features_row_per_step_as_the_env_reported_also_after_a_resume(app: FastAPI, episode_id: int):
    db = app.state.interject.db
    spec, _, _ = store.claim(db, ProtocolCache(), episode_id, "a", 30.0, MODEL, True, task_prior="v2")
    spec = dataclasses.replace(spec, render=False)
    network = development_network()
    _, history, steps = drive_offline(spec, network)
    assert len(steps) == 4  # a 4 s drive
    for out in steps[:2]:
        store.store_frames(db, episode_id, "a", out.rows, [out.features])
    # the process dies after executing step 2 but before storing it; the resume replays steps 0..2
    executed = [k for k, decision in enumerate(history) if decision.kind == "act"]
    resume = EpisodeSim(spec, network).replay(history[: executed[2] + 1])
    assert [row.step_index for row in resume.features] == [0, 1, 2]
    store.store_frames(db, episode_id, "a", resume.rows, resume.features)
    store.store_frames(db, episode_id, "a", resume.rows, resume.features)  # a second resume adds nothing
    store.store_frames(db, episode_id, "a", steps[3].rows, [steps[3].features])

    with pytest.raises(LeaseLostError):
        store.store_frames(db, episode_id, "b", steps[3].rows, [dataclasses.replace(steps[3].features, step_index=4)])

    with db.session() as session:
        stored = session.scalars(
            select(StepFeatures).where(StepFeatures.episode_id == episode_id).order_by(StepFeatures.step_index)
        ).all()
        frames = session.scalar(select(func.count()).select_from(EgoFrame).where(EgoFrame.episode_id == episode_id))
    fields = FeatureRow.__dataclass_fields__
    assert [FeatureRow(**{name: getattr(row, name) for name in fields}) for row in stored] == [
        out.features for out in steps
    ]
    assert frames == STEP_FRAMES * len(steps)


def test_the_first_claim_stamps_the_model_and_the_task_prior_it_was_trained_on(app: FastAPI, episode_id: int):
    db = app.state.interject.db
    store.claim(db, ProtocolCache(), episode_id, "a", 30.0, MODEL, True, task_prior="v2")
    store.claim(db, ProtocolCache(), episode_id, "a", 30.0, MODEL, True, task_prior="v1")  # the same holder again
    with db.session() as session:
        episode = session.get_one(Episode, episode_id)
        assert (episode.model_sha256, episode.task_prior) == (MODEL, "v2")
