# SPDX-License-Identifier: Apache-2.0
"""The classifier -> planner cascade (C++ ``mofeas::cascade`` through ``mofeas._core``).

A :class:`Cascade` loads a TorchScript model exported by ``mofeas export``, scores candidate grasps and
verifies them with the labeller's four stages in the order the mode prescribes:

* ``prefilter``: drop candidates whose logit is below ``tau`` (default: the model's frozen threshold);
* ``rank``: verify every candidate in decreasing score order;
* ``both``: drop below ``tau``, then verify the survivors by decreasing score.

Scoring runs in C++ (libtorch), with the scene encoded once per target and grasps scored in batches.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mofeas import _core

HAVE_CASCADE: bool = bool(getattr(_core, "HAVE_CASCADE", False))
MODES = ("prefilter", "rank", "both")


def _require() -> None:
    if not HAVE_CASCADE:
        raise ImportError(
            "mofeas was built without the C++ cascade (MOFEAS_WITH_TORCH=OFF): reinstall with torch present "
            "(pip install torch==2.13.0 && pip install .)"
        )


class Cascade:
    """A loaded classifier + the labeller as verifier. Thread-safe (see ``cascade.hpp``).

    Args:
        path: an exported model file (``mofeas export``).
        mode: ``prefilter``, ``rank`` or ``both``.
        threshold: ``tau`` on the logit; ``None`` uses the model's frozen threshold.
        batch_size: grasps per classifier call.
        amortize_scene: encode each scene once and score grasp batches against it.
        native_sampling: with ``amortize_scene``, run the model's farthest-point sampling in C++ (the same
            indices as the module's own, ~14x faster); ``False`` runs the module's TorchScript sampling.
        expected_family: refuse a model of another family (``nnet``, ``conv3d``, ``ptx``); ``""`` = any.
        label_settings: :class:`mofeas.LabelSettings` of the verifying labeller.
        seed: run seed of the per-grasp planner seeds.
        robot: a :class:`mofeas.RobotModel`; default the shipped Panda.

    Raises:
        mofeas.FileFormatError: missing, truncated, foreign or mismatched model file.
    """

    def __init__(
        self,
        path: str,
        mode: str = "both",
        threshold: float | None = None,
        batch_size: int = 64,
        amortize_scene: bool = True,
        native_sampling: bool = True,
        expected_family: str = "",
        label_settings: Any = None,
        seed: int = 0,
        robot: Any = None,
    ) -> None:
        _require()
        settings = _core.CascadeSettings()
        settings.mode = mode
        settings.threshold = threshold
        settings.batch_size = batch_size
        settings.amortize_scene = amortize_scene
        settings.native_sampling = native_sampling
        settings.expected_family = expected_family
        if label_settings is not None:
            settings.label = label_settings
        if not isinstance(seed, (int, np.integer)) or not 0 <= int(seed) < 2**64:
            raise ValueError(f"seed = {seed!r}: must be an integer in [0, 2**64)")
        settings.seed = int(seed)
        if robot is not None and not isinstance(robot, _core.RobotModel):
            raise TypeError(
                f"robot must be a mofeas.RobotModel (mofeas.load_panda()), got {type(robot).__name__}"
            )
        if robot is None:  # this package's Panda (the C++ default is the build's idea of where it installs)
            from mofeas.robot import load_panda

            robot = load_panda()
        self._impl = _core.Cascade.load(str(path), settings, robot)

    @property
    def info(self) -> _core.ModelInfo:
        """The model's export metadata, a read-only ``ModelInfo`` (``family``, ``threshold``,
        ``canonicalization``, versions, ``amortized``, ``shared_sampling``, ``sample_points``, ...)."""
        return self._impl.info

    @property
    def threshold(self) -> float:
        """The ``tau`` in use."""
        return self._impl.threshold

    def score(self, points: np.ndarray, segmentation: np.ndarray, grasps: np.ndarray) -> np.ndarray:
        """Logits ``[B]`` of ``grasps [B, 17]`` against ``points [N, 3]`` / ``segmentation [N]`` (0 table,
        1 target, 2 distractor), all in the robot base frame.

        Raises:
            mofeas.InvalidInputError: empty cloud, NaN/Inf, bad segmentation, non-rotation grasps.
        """
        return self._impl.score(points, segmentation, grasps)

    def score_scene(
        self, cloud_points: np.ndarray, object_ids: np.ndarray, grasps: np.ndarray, base_pose: np.ndarray
    ) -> np.ndarray:
        """Logits of every grasp of a shard scene (table frame, per-point object ids, ``T_table_base``)."""
        return self._impl.score_scene(cloud_points, object_ids, grasps, base_pose)

    def candidate_order(self, logits: np.ndarray) -> list[int]:
        """The verification order the mode and ``tau`` give for these logits."""
        return self._impl.candidate_order(np.asarray(logits, np.float32).tolist())

    def find_feasible(
        self,
        cloud_points: np.ndarray,
        object_ids: np.ndarray,
        grasps: np.ndarray,
        base_pose: np.ndarray,
        table_plane: np.ndarray | None = None,
        k: int = 1,
        seeds: list[int] | None = None,
    ) -> _core.CascadeResult:
        """Score, order and verify a shard scene's grasps until ``k`` are feasible (``k <= 0``: all retained).

        Returns a read-only ``CascadeResult``: ``logits [G]``, ``order`` (retained, verification order),
        ``calls`` (``PlannerCall`` per planner call: grasp_index, logit, feasible, failure_stage, iterations,
        seed, seconds, message, trajectory), ``feasible`` (indices into ``calls``), ``stats``
        (``CascadeStats``: candidates, candidates_dropped, planner_calls, feasible_found, classifier_seconds,
        planner_seconds, total_seconds) and ``stopped``.
        """
        if seeds is not None:
            seeds = list(seeds)
            for i, s in enumerate(seeds):
                if not isinstance(s, (int, np.integer)) or not 0 <= int(s) < 2**64:
                    raise ValueError(f"seeds[{i}] = {s!r}: planner seeds are integers in [0, 2**64)")
            seeds = [int(s) for s in seeds]
        return self._impl.find_feasible(cloud_points, object_ids, grasps, base_pose, table_plane, k, seeds)

    @staticmethod
    def set_torch_threads(threads: int) -> None:
        """torch's intra-op threads for C++ scoring (process-wide)."""
        _require()
        _core.Cascade.set_torch_threads(threads)


__all__ = ["HAVE_CASCADE", "MODES", "Cascade"]
