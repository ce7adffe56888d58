# SPDX-License-Identifier: Apache-2.0
"""Benchmark builders: the GraspNet-1Billion reader and the synthetic GraspNet-style generator.

Submodules are imported on demand (``mofeas.data.synth``, ``mofeas.data.graspnet``, ...); none imports torch.
"""
