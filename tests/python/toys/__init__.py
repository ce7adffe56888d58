# SPDX-License-Identifier: Apache-2.0
"""Test-only fixtures that are not part of the shipped package: tiny shards with a geometric toy label
(:mod:`toys.data`) and exported GraspFC models with random weights (:mod:`toys.models`). The tests import them
from here (pytest puts tests/python on ``sys.path``); ctest's model export (tests/cpp/CMakeLists.txt) and the
benchmarks under tools/ add tests/python to ``sys.path`` themselves."""
