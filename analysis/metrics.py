"""The paper's user-study measures (Sec. IV-B, Table I), per participant x condition, as tidy tables.

Every measure uses the participant's non-practice, completed episodes of that condition:

- ``speed_non_adherence_percent``: ``100 * |mean speed - preferred speed| / preferred speed``, the mean over
  every simulation frame (15 Hz) of those episodes; only participants whose stated priority is speed.
- ``lane_adherence``: fraction of simulation frames in the preferred lane (fraction of simulated time); only
  participants whose stated priority is lane.
- ``queries``: questions shown per episode (mean over the episodes).
- ``repetitive``: per episode, the number of decision steps at which the robot asked the same unordered pair
  as at the previous decision step (mean over the episodes). Every query decision counts, also one whose
  answer the robot reused without showing it (repeat rule ``reuse``), since the robot did ask it.
- the five Likert items of the block survey (1..7), under their protocol item ids;
- ``crash_rate``: fraction of episodes in which the ego car collided;
- ``return_stated``: the episode's return under the participant's stated preferences, mean over the episodes:
  the sum over its executed policy steps (``step_features``) of
  ``task_reward(features, task_from_preferences(stated))``, the reward the env pays, normalized to [0, 1] per
  step as the env's configuration does (``normalize_reward``), had its task been the stated one
  (:func:`backend.envs.tasks.task_from_preferences`) under the task prior of the study's network
  (:func:`study_prior`); only participants whose pre-survey states a lane, a speed and a priority, and only
  episodes with stored step features (studies run before the table existed have none).

Result: a long DataFrame with columns ``participant, condition, metric, value, synthetic, protocol_sha256``;
``synthetic`` marks simulated participants (``interject bots``), so they are never mistaken for people.

:func:`episode_metrics` gives the measures of single drives (all but the Likert items, which rate a block)
with each drive's position in its block and its scenario, and :func:`by_position` their mean per condition
and position: how a measure changes over a block's drives. Only where the scenario order varied across
participants (the protocol's ``episodes.order``) is that a change over the block and not over scenarios.
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Iterator

import numpy as np
import pandas as pd
from pydantic import ValidationError

from analysis.data import StudyData
from analysis.stats import mean_se
from backend.envs.highway import RewardFeatures, task_reward
from backend.envs.tasks import DrivingTask, StatedPreferences, TaskPrior, task_from_preferences, task_prior

#: the prior of every network shipped before episodes recorded theirs (database revision 0006)
PRIOR_BEFORE_RECORDING = "v1"
LIKERT_ITEMS = ("important_points", "reasonable_options", "intelligent_questions", "adapted_well", "drove_well")
# (participant, condition, metric, value) and (episode id, metric, value): ids as the tables hold them
MetricRow = tuple[Hashable, Hashable, str, float]
EpisodeMetricRow = tuple[Hashable, str, float]
EPISODE_METRIC_COLUMNS = (
    "participant",
    "condition",
    "episode_id",
    "block_index",
    "position",
    "scenario_index",
    "seed",
    "metric",
    "value",
    "synthetic",
    "protocol_sha256",
)


def synthetic_participants(data: StudyData) -> set[str]:
    """Public ids of the simulated participants (studies from before the flag existed have none)."""
    participants = data["participants"]
    if "is_synthetic" not in participants:
        return set()
    flagged = participants["is_synthetic"].fillna(False).astype(bool)
    return set(participants.loc[flagged, "public_id"])


def stated_preferences(data: StudyData) -> pd.DataFrame:
    """One row per participant who answered the pre-survey: preferred lane, speed [m/s], priority, gender."""
    answers = data["survey_answers"]
    pre = answers[answers["survey"] == "pre"]
    wide = pre.pivot_table(index="participant_id", columns="item_id", values="value_text", aggfunc="first")
    speeds = pre[pre["item_id"] == "preferred_speed_m_s"].set_index("participant_id")["value_number"]
    frame = pd.DataFrame(index=wide.index)
    frame["preferred_lane"] = pd.to_numeric(_answers(wide, "preferred_lane"), errors="coerce")
    frame["preferred_speed_m_s"] = speeds.reindex(frame.index)
    frame["priority"] = _answers(wide, "priority")
    frame["gender"] = _answers(wide, "gender")
    public = data["participants"].set_index("id")["public_id"]
    frame.insert(0, "participant", public.reindex(frame.index).to_numpy())
    return frame.reset_index(names="participant_id")


def _answers(wide: pd.DataFrame, item: str) -> pd.Series:
    """The column of one pre-survey item, all missing when nobody answered it."""
    if item in wide.columns:
        return wide[item]
    return pd.Series(None, index=wide.index, dtype=object)


def stated_by_participant(data: StudyData) -> dict[Hashable, pd.Series]:
    """The :func:`stated_preferences` row of every participant who answered the pre-survey, by public id."""
    return dict(stated_preferences(data).set_index("participant").iterrows())


def study_episodes(data: StudyData) -> pd.DataFrame:
    """Completed, non-practice episodes with their participant (public id) and condition."""
    episodes = data["episodes"]
    chosen = episodes[(~episodes["is_practice"].astype(bool)) & (episodes["status"] == "completed")]
    public = data["participants"].set_index("id")["public_id"]
    chosen = chosen.assign(participant=public.reindex(chosen["participant_id"]).to_numpy())
    columns = ["id", "participant_id", "participant", "condition_id", "block_index", "episode_index", "duration_s"]
    return chosen[columns].rename(columns={"id": "episode_id", "condition_id": "condition"})


def repetitive_steps(asked: Iterable[tuple[int, int, int]]) -> int:
    """Decision steps whose first asked pair equals the previous decision step's last asked pair (the paper's
    repetitive questions: consecutive decision steps asking the same question).

    :param asked: ``(step_index, action_a, action_b)`` of every question of one episode, in the order asked;
        a pair is unordered.
    """
    firsts: dict[int, frozenset[int]] = {}
    lasts: dict[int, frozenset[int]] = {}
    for step, a, b in asked:
        pair = frozenset((int(a), int(b)))
        firsts.setdefault(int(step), pair)
        lasts[int(step)] = pair
    return sum(1 for step, pair in firsts.items() if lasts.get(step - 1) == pair)


def repetitive_count(query_decisions: pd.DataFrame) -> int:
    """:func:`repetitive_steps` of one episode's query decisions (``step_index, sub_index, query_a, query_b``)."""
    ordered = query_decisions.sort_values(["step_index", "sub_index"], kind="stable")
    return repetitive_steps(zip(ordered["step_index"], ordered["query_a"], ordered["query_b"], strict=True))


def _per_episode(data: StudyData, episodes: pd.DataFrame) -> pd.DataFrame:
    """Per episode: shown queries, repetitive count, crash flag."""
    queries = data["queries"]
    shown = queries.groupby("episode_id").size()
    decisions = data["decisions"]
    asked = decisions[decisions["kind"] == "query"]
    repetitive = pd.Series({key: repetitive_count(group) for key, group in asked.groupby("episode_id")}, dtype=float)
    frames = data["ego_frames"]
    crashed = frames.groupby("episode_id")["crashed"].any()
    ids = episodes["episode_id"]
    return episodes.assign(
        queries=shown.reindex(ids).fillna(0).to_numpy(dtype=float),
        repetitive=repetitive.reindex(ids).fillna(0).to_numpy(dtype=float),
        crashed=crashed.reindex(ids).fillna(False).to_numpy(dtype=float),
    )


def participant_metrics(data: StudyData) -> pd.DataFrame:
    """Every measure of the module docstring for every participant x condition (long form)."""
    episodes = study_episodes(data)
    per_episode = _per_episode(data, episodes)
    rows: list[MetricRow] = []
    grouped = per_episode.groupby(["participant", "condition"], sort=True)
    for (participant, condition), group in grouped:
        rows.append((participant, condition, "queries", float(group["queries"].mean())))
        rows.append((participant, condition, "repetitive", float(group["repetitive"].mean())))
        rows.append((participant, condition, "crash_rate", float(group["crashed"].mean())))
    rows += _adherence_rows(data, episodes)
    rows += _return_rows(data, episodes)
    rows += _likert_rows(data)
    frame = pd.DataFrame(rows, columns=["participant", "condition", "metric", "value"])
    frame["synthetic"] = frame["participant"].isin(synthetic_participants(data))
    frame["protocol_sha256"] = data.protocol_sha256
    return frame.sort_values(["metric", "condition", "participant"], kind="stable").reset_index(drop=True)


def _with_stated_preferences(
    data: StudyData, episodes: pd.DataFrame, table: str, by: tuple[str, ...] = ("participant", "condition")
) -> Iterator[tuple[tuple[object, ...], pd.Series, pd.DataFrame]]:
    """(key, stated preferences, rows) for each group by ``by`` (columns of ``episodes``, the participant's
    first) of ``table``'s rows of ``episodes``; participants who stated no preferences are left out."""
    preferences = stated_by_participant(data)
    rows = data[table].merge(episodes[list(dict.fromkeys(("episode_id", "participant", *by)))], on="episode_id")
    for key, group in rows.groupby(list(by), sort=True):
        if key[0] in preferences:
            yield key, preferences[key[0]], group


def _adherence(stated: pd.Series, frames: pd.DataFrame) -> list[tuple[str, float]]:
    """The adherence measure of the stated priority over ``frames`` (ego frames), as (metric, value)."""
    if stated["priority"] == "speed" and np.isfinite(stated["preferred_speed_m_s"]):
        preferred = float(stated["preferred_speed_m_s"])
        mean_speed = float(frames["speed_m_s"].mean())
        return [("speed_non_adherence_percent", 100.0 * abs(mean_speed - preferred) / preferred)]
    if stated["priority"] == "lane" and np.isfinite(stated["preferred_lane"]):
        in_lane = frames["lane_index"].to_numpy() == int(stated["preferred_lane"])
        return [("lane_adherence", float(in_lane.mean()))]
    return []


def _adherence_rows(data: StudyData, episodes: pd.DataFrame) -> list[MetricRow]:
    return [
        (participant, condition, metric, value)
        for (participant, condition), stated, group in _with_stated_preferences(data, episodes, "ego_frames")
        for metric, value in _adherence(stated, group)
    ]


class MixedPriorsError(ValueError):
    """The study's episodes ran with networks trained on different task priors."""


def study_prior(data: StudyData) -> TaskPrior:
    """The task prior of the network the study's episodes ran with (``episodes.task_prior``).

    Stated preferences map to different tasks under different priors (the weights sit at fixed points of the
    prior's ranges), so the analysis must use the network's. Episodes stored before the column existed, or
    exported before it, ran with the first shipped network, whose prior is :data:`PRIOR_BEFORE_RECORDING`.
    """
    episodes = data["episodes"]
    recorded = set(episodes["task_prior"].dropna()) if "task_prior" in episodes else set()
    if len(recorded) > 1:
        raise MixedPriorsError(f"the study's episodes ran with networks of task priors {sorted(recorded)}")
    return task_prior(recorded.pop() if recorded else PRIOR_BEFORE_RECORDING)


def stated_task(stated: pd.Series, prior: TaskPrior) -> DrivingTask | None:
    """The task of a :func:`stated_preferences` row under ``prior``, or None if answers are missing or out of range."""
    try:
        preferences = StatedPreferences(
            preferred_lane=int(stated["preferred_lane"]),
            preferred_speed=float(stated["preferred_speed_m_s"]),
            priority=stated["priority"],
        )
    except (TypeError, ValueError, ValidationError):  # NaN (unanswered) fails int(); pydantic checks the rest
        return None
    return task_from_preferences(preferences, prior)


def reward_features(steps: pd.DataFrame) -> list[RewardFeatures]:
    """The env's reward features of ``step_features`` rows, in row order (an empty gap: no car ahead, infinite)."""
    gaps = pd.to_numeric(steps["gap_m"], errors="coerce").fillna(np.inf).to_numpy(dtype=float)
    columns = zip(
        steps["collision"].to_numpy(dtype=float),
        steps["lane"].to_numpy(dtype=int),
        steps["forward_speed_m_s"].to_numpy(dtype=float),
        gaps,
        steps["lane_change"].to_numpy(dtype=float),
        steps["acceleration_change"].to_numpy(dtype=float),
        steps["on_road"].to_numpy(dtype=float),
        strict=True,
    )
    return [
        RewardFeatures(
            collision=float(collision),
            lane=int(lane),
            forward_speed=float(forward_speed),
            gap=float(gap),
            lane_change=float(lane_change),
            acceleration_change=float(acceleration_change),
            on_road=float(on_road),
        )
        for collision, lane, forward_speed, gap, lane_change, acceleration_change, on_road in columns
    ]


def episode_return(steps: pd.DataFrame, task: DrivingTask) -> float:
    """Sum over an episode's ``step_features`` rows of the normalized reward the env pays under ``task``."""
    ordered = steps.sort_values("step_index", kind="stable")
    return float(sum(task_reward(features, task) for features in reward_features(ordered)))


def _return_rows(data: StudyData, episodes: pd.DataFrame) -> list[MetricRow]:
    rows: list[MetricRow] = []
    prior = study_prior(data)
    for (participant, condition), stated, group in _with_stated_preferences(data, episodes, "step_features"):
        task = stated_task(stated, prior)
        if task is None:
            continue
        returns = [episode_return(episode, task) for _, episode in group.groupby("episode_id", sort=True)]
        rows.append((participant, condition, "return_stated", float(np.mean(returns))))
    return rows


def _likert_rows(data: StudyData) -> list[MetricRow]:
    answers = data["survey_answers"]
    block = answers[(answers["survey"] == "block") & answers["item_id"].isin(LIKERT_ITEMS)]
    assignments = data["condition_assignments"][["participant_id", "block_index", "condition_id"]]
    merged = block.merge(assignments, on=["participant_id", "block_index"], how="inner")
    public = data["participants"].set_index("id")["public_id"]
    merged = merged.assign(participant=public.reindex(merged["participant_id"]).to_numpy())
    columns = zip(
        merged["participant"],
        merged["condition_id"],
        merged["item_id"],
        merged["value_number"].to_numpy(dtype=float),
        strict=True,
    )
    return [(participant, condition, str(item), float(value)) for participant, condition, item, value in columns]


def episode_metrics(data: StudyData) -> pd.DataFrame:
    """The measures of every completed, non-practice drive, one row per drive and measure (long form).

    Per drive: ``queries`` (questions shown), ``repetitive``, ``crash_rate`` (1 if it crashed, else 0),
    ``return_stated`` and the adherence of the stated priority (``speed_non_adherence_percent`` or
    ``lane_adherence`` over the drive's frames), each as the module docstring defines it, for the same
    participants. Columns :data:`EPISODE_METRIC_COLUMNS`: ``position`` is the drive's place in its block
    (1 = first, ``episodes.episode_index + 1``), ``scenario_index`` the index of its seed in the block's seed
    list and ``seed`` the seed.
    """
    episodes = study_episodes(data)
    per_episode = _per_episode(data, episodes)
    rows: list[EpisodeMetricRow] = []
    per_drive = zip(
        per_episode["episode_id"],
        per_episode["queries"].to_numpy(dtype=float),
        per_episode["repetitive"].to_numpy(dtype=float),
        per_episode["crashed"].to_numpy(dtype=float),
        strict=True,
    )
    for episode_id, queries, repetitive, crashed in per_drive:
        rows += [
            (episode_id, "queries", float(queries)),
            (episode_id, "repetitive", float(repetitive)),
            (episode_id, "crash_rate", float(crashed)),
        ]
    by_episode = ("participant", "episode_id")
    for (_, episode_id), stated, frames in _with_stated_preferences(data, episodes, "ego_frames", by_episode):
        rows += [(episode_id, metric, value) for metric, value in _adherence(stated, frames)]
    prior = study_prior(data)
    for (_, episode_id), stated, steps in _with_stated_preferences(data, episodes, "step_features", by_episode):
        task = stated_task(stated, prior)
        if task is not None:
            rows.append((episode_id, "return_stated", episode_return(steps, task)))
    values = pd.DataFrame(rows, columns=["episode_id", "metric", "value"])
    scenarios = data["episodes"][["id", "scenario_index", "seed"]].rename(columns={"id": "episode_id"})
    described = episodes.merge(scenarios, on="episode_id")
    described["position"] = described["episode_index"] + 1
    columns = ["episode_id", "participant", "condition", "block_index", "position", "scenario_index", "seed"]
    frame = described[columns].merge(values, on="episode_id")
    frame["synthetic"] = frame["participant"].isin(synthetic_participants(data))
    frame["protocol_sha256"] = data.protocol_sha256
    frame = frame.sort_values(["metric", "condition", "participant", "position"], kind="stable")
    return frame[list(EPISODE_METRIC_COLUMNS)].reset_index(drop=True)


def by_position(drives: pd.DataFrame, by: str = "position") -> pd.DataFrame:
    """Mean ± SE of each measure per condition and drive position (or ``by`` another column of
    :func:`episode_metrics`, e.g. ``seed`` for the means by scenario).

    Columns ``condition, <by>, metric, n, mean, se``: ``n`` drives (one per participant, who drives each
    position of a condition's block once), SE with ddof = 1 (:func:`analysis.stats.mean_se`).
    """
    rows = []
    for (condition, key, metric), group in drives.groupby(["condition", by, "metric"], sort=True):
        mean, se = mean_se(group["value"].to_numpy())
        rows.append((condition, key, metric, int(group["value"].notna().sum()), mean, se))
    return pd.DataFrame(rows, columns=["condition", by, "metric", "n", "mean", "se"])
