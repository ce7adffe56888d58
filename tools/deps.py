# SPDX-License-Identifier: Apache-2.0
"""Print the project's dependencies (and chosen extras) from pyproject.toml, one per argument."""
import argparse
import pathlib
import tomllib

parser = argparse.ArgumentParser()
parser.add_argument("--extras", default="")
args = parser.parse_args()
meta = tomllib.loads((pathlib.Path(__file__).parent.parent / "pyproject.toml").read_text())["project"]
reqs = list(meta["dependencies"])
for extra in filter(None, args.extras.split(",")):
    reqs += meta["optional-dependencies"][extra]
print(" ".join(f"'{r}'" if False else r for r in reqs))
