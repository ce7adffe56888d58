# SPDX-License-Identifier: Apache-2.0
"""Cascade evaluation (``mofeas eval-cascade``): the paper's Tables 2 (latency), 6 (pre-filtering) and 7
(ranking) from labelled shards.

The planner is mofeas' labeller (its four stages: IK, pre-grasp IK, RRT-Connect, approach). Every
candidate is labelled once; its verdict and wall-clock time are what the planner would spend on it when
the cascade calls it, so each cascade mode is evaluated on the same labels:

* Table 2: per-query latency of the planner (feasible / infeasible: mean, median, p95) and of each
  classifier at batch 1 (scene encoding included), with the speedup over the infeasible-planner mean.
* Table 6: pre-filtering at ``tau`` (the model's frozen threshold unless given): planner calls, total
  planner time, speedup over calling the planner on every candidate, feasible grasps retained.
* Table 7: ranking: mean time to the first verified feasible grasp of a scene in score order against a
  random scan (the expectation over seeded random orders), speedup, top-1 accuracy; the same for
  pre-filter + rank ("both").

:mod:`mofeas.cascade_eval.replay` reads (or makes) the labels through :mod:`mofeas.io` and replays the modes
on them (:func:`~mofeas.cascade_eval.replay.evaluate` is the whole run); :mod:`mofeas.cascade_eval.report`
formats the tables and writes the files.
"""
