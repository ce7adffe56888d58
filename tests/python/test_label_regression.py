# SPDX-License-Identifier: Apache-2.0
"""Labels do not move unless meant to (issue 17's "must not change"): the committed regression shards, labelled
now with both target-exclusion rules, give the label columns recorded in data/regression/label_digests.json.

The shards are inputs, committed (not regenerated) so that only the labeller is under test: a tabletop Novel
scene of the documented Table-1 draw and a seen shelf scene with IK and path-stage failures, both written by
`mofeas synth` in December 2026 (seed 0). The digests were written by label_digests.py with the labeller of
the commit that added them; a change meant to move labels rewrites them with audit figures before and after."""

from __future__ import annotations

import json

import label_digests
import pytest

EXPECTED = json.loads((label_digests.DATA / "label_digests.json").read_text())


def test_the_regression_set_covers_every_stage_it_should():
    stages = {}
    for files in EXPECTED.values():
        for entry in files.values():
            for scene in entry["scenes"].values():
                for code, n in enumerate(scene["stages"]):
                    stages[code] = stages.get(code, 0) + n
    # feasible, ik, pre-grasp ik, path and approach failures all appear (codes 0-4)
    assert all(stages.get(code, 0) > 0 for code in range(5)), stages


@pytest.mark.parametrize("rule", sorted(label_digests.RULES))
def test_labels_match_the_recorded_digests(rule, tmp_path):
    got = label_digests.digests(label_digests.label(tmp_path, rule))
    want = EXPECTED[rule]
    assert sorted(got) == sorted(want)
    for name, entry in want.items():
        assert got[name]["link_names"] == entry["link_names"], name
        for key, scene in entry["scenes"].items():
            moved = [c for c in scene if got[name]["scenes"][key][c] != scene[c]]
            assert not moved, (
                f"{rule} rule, {name} {key}: {moved} moved (stages now {got[name]['scenes'][key]['stages']}, "
                f"recorded {scene['stages']})"
            )
