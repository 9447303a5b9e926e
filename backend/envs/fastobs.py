"""An exact fast path for highway-env's Kinematics observation of the paper's configuration.

With the vectorised road (:mod:`backend.envs.vectorroad`) the observation became the largest part of a policy
step: ``KinematicObservation.observe`` builds pandas frames from one ``to_dict`` per vehicle (each computing
every feature, lane offsets included), and normalises and clips them column by column. For the paper's
configuration (features presence, x, y, vx, vy; normalised and clipped; the closest vehicles sorted, none
behind; no road objects) :class:`FastKinematicObservation` computes the same float32 array over numpy arrays:

* which vehicles are seen: ``np.linalg.norm(v.position - ego.position) < PERCEPTION_DISTANCE`` is
  ``sqrt(d.dot(d))`` (numpy's own definition), computed with the checked row-wise dot of
  :mod:`backend.envs.exactmath` and ``np.sqrt`` (correctly rounded everywhere); the stock test
  ``-2 * LENGTH < lane_distance_to(v)`` on the ego lane's exact coordinates; then Python's stable sort by the
  absolute lane distance, first four;
* each row is ``to_dict(origin=ego)``'s difference of positions and of velocities ``speed * [cos, sin]``;
* ``utils.lmap`` and pandas' ``clip`` are the same element-wise operations in the same order (pandas evaluates
  ``y0 + (v - x0) * (y1 - y0) / (x1 - x0)`` with numpy on arrays this small, and its clip keeps NaN and
  replaces what fails ``>= lower``, then ``<= upper``); ``features_range`` is filled on the first call exactly as
  stock does, from the observer's side lanes then.

Any other configuration, or a road with objects, takes the stock ``observe``. ``tests/envs/test_vectorroad.py``
and ``tests/envs/test_fastroad.py`` compare the observations of whole episodes with stock's.
"""

from __future__ import annotations

import numpy as np
from highway_env.envs.common.observation import KinematicObservation
from highway_env.road.lane import AbstractLane
from highway_env.vehicle.kinematics import Vehicle

from backend.envs import exactmath

FEATURES = ["presence", "x", "y", "vx", "vy"]


class FastKinematicObservation(KinematicObservation):
    """``KinematicObservation`` whose ``observe`` equals stock's bit for bit, without pandas (module docstring)."""

    # highway-env is untyped: the attribute this class fills, as stock fills it
    features_range: dict[str, list[float]] | None

    def _applies(self) -> bool:
        road = self.env.road
        return bool(
            road
            and not road.objects
            and list(self.features) == FEATURES
            and self.normalize
            and self.clip
            and self.order == "sorted"
            and not self.absolute
            and not self.see_behind
            and self.vehicles_count >= 1
        )

    def observe(self) -> np.ndarray:
        if not self._applies():
            return super().observe()
        ego = self.observer_vehicle
        road = self.env.road
        others = [v for v in road.vehicles if v is not ego]
        ego_velocity = ego.velocity
        rows = [np.array([1.0, ego.position[0], ego.position[1], ego_velocity[0], ego_velocity[1]])]
        seen = self._seen(ego, others) if others else []
        if seen:
            seen_rows = np.array([(v.position[0], v.position[1], v.speed, v.heading) for v in seen], dtype=np.float64)
            heading = seen_rows[:, 3].copy()
            relative = np.empty((len(seen), 5))
            relative[:, 0] = 1.0
            relative[:, 1] = seen_rows[:, 0] - ego.position[0]
            relative[:, 2] = seen_rows[:, 1] - ego.position[1]
            relative[:, 3] = seen_rows[:, 2] * exactmath.cos(heading) - ego_velocity[0]
            relative[:, 4] = seen_rows[:, 2] * exactmath.sin(heading) - ego_velocity[1]
            rows += list(relative)
        table = np.array(rows, dtype=np.float64)
        self._normalise(table)
        if table.shape[0] < self.vehicles_count:
            table = np.concatenate([table, np.zeros((self.vehicles_count - table.shape[0], len(FEATURES)))])
        return table.astype(self.space().dtype)

    def _seen(self, ego: Vehicle, others: list[Vehicle]) -> list[Vehicle]:
        """``Road.close_objects_to(ego, PERCEPTION_DISTANCE, count, see_behind=False, sort=True)``."""
        positions = np.array([v.position for v in others], dtype=np.float64)
        difference = np.ascontiguousarray(positions - ego.position)
        distance = np.sqrt(exactmath.dot2(difference, difference))
        lane = ego.lane
        ego_s = lane.local_coordinates(ego.position)[0]
        along = np.array([lane.local_coordinates(p)[0] for p in positions]) - ego_s
        keep = (distance < self.env.PERCEPTION_DISTANCE) & (along > -2 * ego.LENGTH)
        kept = np.flatnonzero(keep)
        order = kept[np.argsort(np.abs(along[kept]), kind="stable")]
        count = self.vehicles_count - 1
        chosen = order[:count].tolist() if count else order.tolist()
        return [others[k] for k in chosen][-self.vehicles_count + 1 :]

    def _normalise(self, table: np.ndarray) -> None:
        """``normalize_obs`` on the columns of ``table`` in place (the stock ranges, filled on first use)."""
        if not self.features_range:
            side_lanes = self.env.road.network.all_side_lanes(self.observer_vehicle.lane_index)
            self.features_range = {
                "x": [-5.0 * Vehicle.MAX_SPEED, 5.0 * Vehicle.MAX_SPEED],
                "y": [-AbstractLane.DEFAULT_WIDTH * len(side_lanes), AbstractLane.DEFAULT_WIDTH * len(side_lanes)],
                "vx": [-2 * Vehicle.MAX_SPEED, 2 * Vehicle.MAX_SPEED],
                "vy": [-2 * Vehicle.MAX_SPEED, 2 * Vehicle.MAX_SPEED],
            }
        for feature, (low, high) in self.features_range.items():
            if feature not in FEATURES:
                continue
            column = FEATURES.index(feature)
            mapped = -1 + (table[:, column] - low) * (1 - -1) / (high - low)
            keep_low = np.isnan(mapped) | (mapped >= -1)
            mapped = np.where(keep_low, mapped, -1)
            keep_high = np.isnan(mapped) | (mapped <= 1)
            table[:, column] = np.where(keep_high, mapped, 1)
