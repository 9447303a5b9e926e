"""The paper's driving world: highway-env at the paper's configuration with a task-parameterised reward.

Configuration (paper, Sec. IV-A): 4 lanes, 50 other vehicles, 40 s episodes, simulation at 15 Hz and decisions
at 1 Hz (one policy step = 15 sub-steps), DiscreteMetaAction {0 LANE_LEFT, 1 IDLE, 2 LANE_RIGHT, 3 FASTER,
4 SLOWER}, Kinematics observation 5 x 5 (presence, x, y, vx, vy). An episode terminates when the ego car crashes
and is truncated at 40 simulated seconds.

The reward (see :meth:`InterjectHighwayEnv.reward_parts`) is the weighted sum of named parts, each in [0, 1]::

    collision            1 if the ego car crashed                                    weight -1
    lane                 1 - |lane - preferred_lane| / 3 (target lane, as stock)     weight  task.lane_weight
    speed                max(0, 1 - |v - desired_speed| / speed_tolerance)           weight  task.speed_weight
    lane_change          1 if this step began a lane change                          weight -task.lane_change_penalty
    acceleration_change  1 if the action is FASTER/SLOWER and the previous          weight -task.accel_change_penalty
                         step's longitudinal command was different
    following            max(0, 1 - gap / following_distance) to the car ahead       weight -1

``v`` is the forward speed ``speed * cos(heading)`` and ``gap`` the centre-to-centre distance along the ego
lane. The sum is mapped linearly from [sum of negative weights, sum of positive weights] onto [0, 1] and set to
0 off-road. The acceleration-change part is the intended change-of-command term: the previous command is
remembered (the original prototype never updated it, so it charged every FASTER/SLOWER).

``fast=True`` installs :class:`~backend.envs.vectorroad.VectorRoad` (the IDM vehicles of a sub-step decided
and moved over arrays, on top of :class:`~backend.envs.fastroad.FastRoad`'s shortcuts) and lets the vehicles clip
scalars with :mod:`~backend.envs.scalarclip` and observes with
:class:`~backend.envs.fastobs.FastKinematicObservation`; all equal stock highway-env bit for bit. ``fast=False``
keeps the stock ``Road``, ``np.clip`` and observation. :attr:`InterjectHighwayEnv.FAST_ROAD` names the road
``fast=True`` installs (the benchmark and the tests set it to ``FastRoad`` to compare the two fast roads).
Frames of all 15 sub-steps of a step are captured when ``capture_frames=True`` (with ``render_mode="rgb_array"``);
:meth:`~InterjectHighwayEnv.snapshot`, :meth:`~InterjectHighwayEnv.restore` and
:meth:`~InterjectHighwayEnv.preview` serve query previews, and :func:`replay` rebuilds an episode from (seed, actions).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import register, registry
from highway_env import utils
from highway_env.envs.common.graphics import EnvViewer
from highway_env.envs.common.observation import KinematicObservation, ObservationType
from highway_env.envs.highway_env import HighwayEnv
from highway_env.road.road import Road, RoadNetwork

from backend.envs import lanegraphics, scalarclip
from backend.envs.errors import EnvError, SnapshotError
from backend.envs.fastobs import FastKinematicObservation
from backend.envs.fastroad import FastRoad
from backend.envs.frames import ensure_offscreen_video, grab_frame
from backend.envs.tasks import (
    DEFAULT_PRIOR,
    ENCODING_SIZE,
    LANES_COUNT,
    DrivingTask,
    TaskPrior,
    default_task,
    sample_task,
    task_prior,
)
from backend.envs.vectorroad import VectorRoad

lanegraphics.install()  # exact: the same pixels as stock highway-env, drawn faster
scalarclip.install()  # exact: the same numbers as stock np.clip, without numpy's dispatch for scalars

ENV_ID = "interject/Highway-v0"
CONDITIONED_ENV_ID = "interject/HighwayConditioned-v0"

LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER = range(5)
ACTION_NAMES = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")

#: the 3 longitudinal commands remembered for the acceleration-change part: index of FASTER, SLOWER, other
_COMMAND_OTHER = 2

#: stream key of the task generator: tasks drawn at reset(seed) never consume the traffic's random numbers
_TASK_STREAM = 1

#: parts of the reward and their fixed weights; the task supplies the others (module docstring)
COLLISION_WEIGHT = -1.0
FOLLOWING_WEIGHT = -1.0

PAPER_CONFIG: dict[str, Any] = {
    "observation": {"type": "Kinematics", "vehicles_count": 5, "features": ["presence", "x", "y", "vx", "vy"]},
    "action": {"type": "DiscreteMetaAction"},
    "lanes_count": LANES_COUNT,
    "vehicles_count": 50,
    "duration": 40,  # [s]
    "simulation_frequency": 15,  # [Hz]
    "policy_frequency": 1,  # [Hz]
    "normalize_reward": True,
    "offroad_terminal": False,
    "task_prior": DEFAULT_PRIOR.name,  # ours: the prior tasks are drawn from and encoded with (tasks.PRIORS)
}


def _command(action: int) -> int:
    """Longitudinal command of an action: 0 FASTER, 1 SLOWER, 2 neither."""
    return {FASTER: 0, SLOWER: 1}.get(int(action), _COMMAND_OTHER)


@dataclass(frozen=True)
class SubStep:
    """The ego car after one 15 Hz sub-step (what the study stores per frame)."""

    time: float  # [s] since reset
    x: float  # [m]
    y: float  # [m]
    heading: float  # [rad]
    speed: float  # [m/s]
    lane: int
    crashed: bool
    on_road: bool


@dataclass(frozen=True)
class Snapshot:
    """The full simulation state of one env at one instant; restore it any number of times."""

    owner: int
    state: dict[str, Any] = field(repr=False)


@dataclass(frozen=True)
class Preview:
    """A short rollout of one option from a snapshot: its frames, ego sub-steps and outcome."""

    action: int
    frames: list[np.ndarray]
    substeps: list[SubStep]
    reward: float
    crashed: bool


class InterjectHighwayEnv(HighwayEnv):
    """highway-env at the paper's configuration with the task-parameterised reward of the module docstring.

    :param config: overrides of :data:`PAPER_CONFIG` (highway-env keys, e.g. ``screen_width``).
    :param render_mode: ``"rgb_array"`` for off-screen frames (needs ``SDL_VIDEODRIVER=offscreen``, which is
        set if unset), or None.
    :param fast: install the exact :attr:`FAST_ROAD` (:class:`~backend.envs.vectorroad.VectorRoad`), clip scalars
        with the exact :mod:`~backend.envs.scalarclip` and draw frames with the exact fast lane markings of
        :mod:`~backend.envs.lanegraphics` (else the stock ``Road``, ``np.clip`` and drawing).
    :param task: the task of every episode; None draws one from the prior at every reset. A
        ``reset(options={"task": ...})`` overrides either for that episode.
    :param capture_frames: keep the frames of all sub-steps of the last step in :attr:`frames`.
    :param record_traffic: keep every vehicle's (x, y, heading, speed, crashed, lane, target lane) after each
        sub-step of the last step in :attr:`traffic` (for exactness checks and replays).
    :param conditioned: observe the task-conditioned vector of :meth:`conditioned_observation` instead of the
        5 x 5 Kinematics array (what the task-conditioned Q-networks take).
    """

    #: the road ``fast=True`` installs; ``FastRoad`` (the scalar fast road) in the benchmark's comparison
    FAST_ROAD: type[FastRoad] = VectorRoad
    #: whether ``fast=True`` also installs the fast observation (the benchmark's "fast road before" has not)
    FAST_OBSERVATION = True

    # highway-env is untyped: the attributes of its env this class reassigns, as they are
    observation_space: gym.spaces.Box
    observation_type: ObservationType
    viewer: EnvViewer | None

    def __init__(
        self,
        config: dict | None = None,
        render_mode: str | None = None,
        *,
        fast: bool = True,
        task: DrivingTask | None = None,
        capture_frames: bool = False,
        record_traffic: bool = False,
        conditioned: bool = False,
    ) -> None:
        if render_mode == "rgb_array":
            ensure_offscreen_video()
        self.fast = fast
        self.fixed_task = task
        self.task: DrivingTask = task or default_task()
        self.capture_frames = capture_frames
        self.record_traffic = record_traffic
        self.conditioned = conditioned
        self.frames: list[np.ndarray] = []
        self.substeps: list[SubStep] = []
        self.traffic: list[np.ndarray] = []
        self.previous_command = _COMMAND_OTHER
        self.last_features: RewardFeatures | None = None
        self._task_rng: np.random.Generator | None = None
        self._reseeded = False
        self._step_context: tuple[int, Any] | None = None
        super().__init__(config=config, render_mode=render_mode)

    @property
    def prior(self) -> TaskPrior:
        """The task prior of the configuration (``config["task_prior"]``): tasks are drawn from it and encoded
        with it."""
        return task_prior(self.config["task_prior"])

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        utils.update_config(config, copy.deepcopy(PAPER_CONFIG))
        return config

    # -- episode life cycle -------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset; ``options["task"]`` (a DrivingTask or its encoding) fixes this episode's task."""
        options = dict(options or {})
        self._pending_task = self._as_task(options.pop("task")) if "task" in options else None
        self._reseeded = seed is not None or self._task_rng is None
        with nullcontext() if self.fast else scalarclip.stock_clip():
            obs, info = super().reset(seed=seed, options=options or None)
        info["task"] = self.task
        return self._observation(obs), info

    def _reset(self) -> None:
        if self._reseeded or self._task_rng is None:
            self._task_rng = np.random.default_rng(self.np_random.bit_generator.seed_seq.spawn(_TASK_STREAM)[-1])
        if self._pending_task is not None:
            self.task = self._pending_task
        elif self.fixed_task is not None:
            self.task = self.fixed_task
        else:
            self.task = sample_task(self._task_rng, self.prior)
        self.previous_command = _COMMAND_OTHER
        self.frames, self.substeps, self.traffic = [], [], []
        super()._reset()

    def define_spaces(self) -> None:
        """Stock spaces, with the Kinematics box narrowed to [-1, 1]: the paper's observation is normalised and
        clipped, and a bounded space is what gymnasium's checker (and SB3) expect."""
        super().define_spaces()
        obs_config = self.config["observation"]
        if self.fast and self.FAST_OBSERVATION and type(self.observation_type) is KinematicObservation:
            self.observation_type = FastKinematicObservation(self, **obs_config)
        if obs_config.get("normalize", True) and obs_config.get("clip", True):
            shape = self.observation_space.shape
            self.observation_space = gym.spaces.Box(low=-1.0, high=1.0, shape=shape, dtype=np.float32)
        if self.conditioned:
            inner = self.observation_space
            low = np.concatenate([inner.low.ravel(), np.zeros(ENCODING_SIZE + 3)]).astype(np.float32)
            high = np.concatenate([inner.high.ravel(), np.ones(ENCODING_SIZE + 3)]).astype(np.float32)
            self.observation_space = gym.spaces.Box(low=low, high=high, dtype=np.float32)

    def _create_road(self) -> None:
        road_class = self.FAST_ROAD if self.fast else Road
        self.road = road_class(
            network=RoadNetwork.straight_road_network(self.config["lanes_count"], speed_limit=30),
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
            neighbour_vehicles_connected_lanes=self.config["neighbour_vehicles_connected_lanes"],
        )

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One policy step (15 sub-steps); ``info`` carries the reward parts and the ego sub-steps."""
        if not self.action_space.contains(action):
            raise EnvError(f"action must be one of 0..{self.action_space.n - 1}, got {action!r}")
        self.frames, self.substeps, self.traffic = [], [], []
        self._step_context = (_command(action), self.vehicle.target_lane_index)
        try:
            with nullcontext() if self.fast else scalarclip.stock_clip():
                obs, reward, terminated, truncated, info = super().step(action)
            self._after_substep()
        finally:
            self.previous_command = self._step_context[0]
            self._step_context = None
        info["task"] = self.task
        info["substeps"] = list(self.substeps)
        info["features"] = self.last_features
        return self._observation(obs), reward, terminated, truncated, info

    def _simulate(self, action: int | None = None) -> None:
        """highway-env's sub-steps, inside the vector road's :meth:`~backend.envs.vectorroad.VectorRoad.carried_state`:
        between two of its sub-steps only the road and the ego car's action write a vehicle."""
        carried = getattr(self.road, "carried_state", None)
        with nullcontext() if carried is None else carried():
            super()._simulate(action)

    def _as_task(self, value: DrivingTask | np.ndarray) -> DrivingTask:
        """A task given as itself or as its encoding under this env's prior."""
        if isinstance(value, DrivingTask):
            return value
        return self.prior.decode(np.asarray(value))

    def _observation(self, kinematics: np.ndarray) -> np.ndarray:
        return self.conditioned_observation(kinematics) if self.conditioned else kinematics

    def conditioned_observation(self, kinematics: np.ndarray) -> np.ndarray:
        """Kinematics (flattened), the task encoding, and the last longitudinal command (one-hot FASTER, SLOWER,
        neither): the acceleration-change reward depends on that command, so with it the problem is Markov."""
        command = np.zeros(3, dtype=np.float32)
        command[self.previous_command] = 1.0
        return np.concatenate([np.asarray(kinematics, dtype=np.float32).ravel(), self.task.encode(self.prior), command])

    def _automatic_rendering(self) -> None:
        """Called by highway-env after every sub-step but the last: capture that sub-step."""
        self._after_substep()

    def _after_substep(self) -> None:
        ego = self.vehicle
        dt = 1 / self.config["simulation_frequency"]
        self.substeps.append(
            SubStep(
                time=float(self.steps * dt),
                x=float(ego.position[0]),
                y=float(ego.position[1]),
                heading=float(ego.heading),
                speed=float(ego.speed),
                lane=int(ego.lane_index[2]),
                crashed=bool(ego.crashed),
                on_road=bool(ego.on_road),
            )
        )
        if self.record_traffic:
            self.traffic.append(traffic_state(self.road))
        if self.capture_frames and self.render_mode == "rgb_array":
            self.frames.append(self.capture_frame())

    def capture_frame(self) -> np.ndarray:
        """Draw the current state off screen; the same picture as ``render()``, as a contiguous RGB array."""
        if self.render_mode != "rgb_array":
            raise EnvError('frames need render_mode="rgb_array"')
        if self.viewer is None:
            self.viewer = EnvViewer(self)
        with nullcontext() if self.fast else lanegraphics.stock_lane_graphics():
            self.viewer.display()
        return grab_frame(self.viewer)

    # -- reward ---------------------------------------------------------------------------------------------

    def _rewards(self, action: int) -> dict[str, float]:
        return self.reward_parts()

    def reward_features(self) -> RewardFeatures:
        """What the reward reads from the current state and the step that led to it, before any task."""
        ego = self.vehicle
        front, _ = self.road.neighbour_vehicles(ego, ego.lane_index)
        lane_change = acceleration_change = 0.0
        if self._step_context is not None:
            command, lane_before = self._step_context
            lane_change = float(ego.target_lane_index != lane_before)
            acceleration_change = float(command != _COMMAND_OTHER and command != self.previous_command)
        return RewardFeatures(
            collision=float(ego.crashed),
            lane=int(ego.target_lane_index[2]),
            forward_speed=float(ego.speed * np.cos(ego.heading)),
            gap=float(ego.lane_distance_to(front)) if front is not None else np.inf,
            lane_change=lane_change,
            acceleration_change=acceleration_change,
            on_road=float(bool(ego.on_road)),
        )

    def reward_parts(self) -> dict[str, float]:
        """The named reward parts of the current state and the step that led to it (module docstring)."""
        return reward_parts_for(self.reward_features(), self.task)

    def reward_weights(self) -> dict[str, float]:
        """The weight of every reward part except ``on_road`` (a multiplier) under the current task."""
        return reward_weights_for(self.task)

    def _reward(self, action: int) -> float:
        self.last_features = self.reward_features()
        parts = reward_parts_for(self.last_features, self.task)
        return combine_reward(parts, reward_weights_for(self.task), normalize=self.config["normalize_reward"])

    # -- snapshots and previews -----------------------------------------------------------------------------

    #: everything a step reads or writes; copied together so shared references (the road's and the env's
    #: random generator, the ego car in the road's vehicle list) stay shared
    _SNAPSHOT_FIELDS = (
        "road",
        "controlled_vehicles",
        "_np_random",
        "_task_rng",
        "time",
        "steps",
        "done",
        "task",
        "previous_command",
    )

    def snapshot(self) -> Snapshot:
        """The full simulation state now (traffic, ego, random generators, clock, task, command memory)."""
        state = {name: getattr(self, name) for name in self._SNAPSHOT_FIELDS}
        return Snapshot(owner=id(self), state=copy.deepcopy(state))

    def restore(self, snapshot: Snapshot) -> None:
        """Return to ``snapshot``'s state; the snapshot itself stays intact for further restores."""
        if snapshot.owner != id(self):
            raise SnapshotError("a snapshot can only be restored into the env it was taken from")
        for name, value in copy.deepcopy(snapshot.state).items():
            setattr(self, name, value)

    @contextmanager
    def _rolled_back(self, frames: bool) -> Iterator[None]:
        """Steps taken inside are undone on leaving: the state, the random generators and the last step's records
        come back exactly as they were; ``frames`` says whether those steps render."""
        saved = self.snapshot()
        records = (self.frames, self.substeps, self.traffic, self.last_features)
        flags = (self.capture_frames, self.record_traffic)
        self.capture_frames, self.record_traffic = frames, False
        try:
            yield
        finally:
            self.capture_frames, self.record_traffic = flags
            self.restore(saved)
            self.frames, self.substeps, self.traffic, self.last_features = records

    def crash_step(self, action: int, policy_steps: int = 1, then: int = IDLE) -> int | None:
        """The policy step (1-based) in which the ego car crashes if it takes ``action`` and then ``then``, or None
        if it does not within ``policy_steps`` (or the episode ends first); the env is left exactly as it was.

        The same rollout as :meth:`preview` without frames, so the safety filter (:mod:`backend.envs.safety`) can
        ask it of every decision cheaply.
        """
        with self._rolled_back(frames=False):
            for k in range(policy_steps):
                _, _, terminated, truncated, _ = self.step(action if k == 0 else then)
                if terminated and self.vehicle.crashed:
                    return k + 1
                if terminated or truncated:
                    return None
        return None

    def preview(self, action: int, policy_steps: int = 1, then: int = IDLE) -> Preview:
        """Roll ``action`` out (then ``then`` for the remaining policy steps), render it, and come back.

        The env's state, random generator and last-step records are exactly as before the call.
        """
        frames: list[np.ndarray] = []
        substeps: list[SubStep] = []
        reward, crashed = 0.0, False
        with self._rolled_back(frames=True):
            for k in range(policy_steps):
                _, step_reward, terminated, _, _ = self.step(action if k == 0 else then)
                frames += self.frames
                substeps += self.substeps
                reward += step_reward
                crashed = crashed or terminated
                if terminated:
                    break
        return Preview(action=int(action), frames=frames, substeps=substeps, reward=reward, crashed=crashed)


@dataclass(frozen=True)
class RewardFeatures:
    """The task-independent quantities the reward of one step is computed from.

    Recording them (``info["features"]``) lets a trajectory be scored under any other task without
    simulating it again: :func:`task_reward` gives exactly the reward the env would have paid.
    """

    collision: float  # 1 if the ego car crashed
    lane: int  # target lane index, 0 = leftmost
    forward_speed: float  # [m/s] speed * cos(heading)
    gap: float  # [m] distance to the car ahead in the ego lane (inf if none)
    lane_change: float  # 1 if this step began a lane change
    acceleration_change: float  # 1 if this step changed the longitudinal command to FASTER or SLOWER
    on_road: float  # 1 on the road, else 0 (a multiplier of the reward)


def reward_parts_for(features: RewardFeatures, task: DrivingTask) -> dict[str, float]:
    """The named parts of the module docstring, each in [0, 1], for ``task``."""
    return {
        "collision": features.collision,
        "lane": 1.0 - abs(features.lane - task.preferred_lane) / (LANES_COUNT - 1),
        "speed": max(0.0, 1.0 - abs(features.forward_speed - task.desired_speed) / task.speed_tolerance),
        "lane_change": features.lane_change,
        "acceleration_change": features.acceleration_change,
        "following": max(0.0, 1.0 - features.gap / task.following_distance),
        "on_road": features.on_road,
    }


def reward_weights_for(task: DrivingTask) -> dict[str, float]:
    """The weight of every part except ``on_road`` (a multiplier) under ``task``."""
    return {
        "collision": COLLISION_WEIGHT,
        "lane": task.lane_weight,
        "speed": task.speed_weight,
        "lane_change": -task.lane_change_penalty,
        "acceleration_change": -task.accel_change_penalty,
        "following": FOLLOWING_WEIGHT,
    }


def task_reward(features: RewardFeatures, task: DrivingTask, normalize: bool = True) -> float:
    """The reward the env pays for a step with these features under ``task``."""
    return combine_reward(reward_parts_for(features, task), reward_weights_for(task), normalize=normalize)


def combine_reward(parts: dict[str, float], weights: dict[str, float], normalize: bool = True) -> float:
    """Weighted sum of the parts, mapped from its attainable range onto [0, 1], times ``on_road``."""
    total = sum(weights[name] * parts[name] for name in weights)
    if normalize:
        low = sum(min(weight, 0.0) for weight in weights.values())
        high = sum(max(weight, 0.0) for weight in weights.values())
        total = (total - low) / (high - low)
    return float(total * parts["on_road"])


def traffic_state(road: Road) -> np.ndarray:
    """Every vehicle's (x, y, heading, speed, crashed, lane, target lane) as a float64 array, in the road's order
    (lanes by their number on the road; a vehicle without a target lane repeats its lane)."""
    return np.array(
        [
            (
                v.position[0],
                v.position[1],
                v.heading,
                v.speed,
                float(v.crashed),
                v.lane_index[2],
                getattr(v, "target_lane_index", v.lane_index)[2],
            )
            for v in road.vehicles
        ],
        dtype=np.float64,
    )


def replay(
    env: InterjectHighwayEnv, seed: int, actions: list[int], task: DrivingTask | None = None
) -> tuple[np.ndarray, dict]:
    """Rebuild an episode from its seed and executed actions; returns the last observation and info.

    With the same task (drawn from the prior at ``reset(seed)`` when ``task`` is None and the env has no fixed
    task) the traffic, the frames and the rewards equal the original's bit for bit.
    """
    options = {"task": task} if task is not None else None
    obs, info = env.reset(seed=seed, options=options)
    for action in actions:
        obs, _, _, _, info = env.step(action)
    return obs, info


def register_envs() -> None:
    """Register :data:`ENV_ID` and :data:`CONDITIONED_ENV_ID` with gymnasium (idempotent)."""
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="backend.envs.highway:InterjectHighwayEnv")
    if CONDITIONED_ENV_ID not in registry:
        register(
            id=CONDITIONED_ENV_ID, entry_point="backend.envs.highway:InterjectHighwayEnv", kwargs={"conditioned": True}
        )


register_envs()
