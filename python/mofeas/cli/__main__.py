# SPDX-License-Identifier: Apache-2.0
"""``python -m mofeas.cli``: the ``mofeas`` script."""

import sys

from mofeas.cli import main

sys.exit(main())
