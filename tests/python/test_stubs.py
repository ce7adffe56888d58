# SPDX-License-Identifier: Apache-2.0
"""The type stub of the extension: the build writes ``_core.pyi`` next to the built ``_core*.so`` (pybind11-stubgen,
cpp/CMakeLists.txt) and the wheel installs it there with ``py.typed``. It must name everything the module binds,
with the arguments' names."""

from __future__ import annotations

import ast
import inspect
import pathlib

import mofeas
import pytest
from mofeas import _core

# The real file: in a development tree python/mofeas/_core*.so is a link into the build folder, which holds the stub.
STUB = pathlib.Path(_core.__file__).resolve().with_name("_core.pyi")


@pytest.fixture(scope="module")
def stub() -> ast.Module:
    assert STUB.is_file(), (
        f"{STUB} is missing: the build writes it next to {pathlib.Path(_core.__file__).resolve()}"
    )
    return ast.parse(STUB.read_text())


def _top_level(stub: ast.Module) -> tuple[dict[str, ast.ClassDef], dict[str, ast.FunctionDef]]:
    classes = {n.name: n for n in stub.body if isinstance(n, ast.ClassDef)}
    functions = {n.name: n for n in stub.body if isinstance(n, ast.FunctionDef)}
    return classes, functions


def test_the_stub_names_every_bound_class_and_function(stub):
    classes, functions = _top_level(stub)
    bound_classes = {n for n, v in vars(_core).items() if not n.startswith("_") and inspect.isclass(v)}
    bound_functions = {n for n, v in vars(_core).items() if not n.startswith("_") and inspect.isbuiltin(v)}
    assert set(classes) == bound_classes, "the stub is stale: rebuild (cmake --build) to regenerate it"
    assert set(functions) == bound_functions
    for name in (
        "IkBatchResult",
        "SceneSettings",
        "CheckerSettings",
        "GeometrySettings",
        "ScenePlanSettings",
    ):
        assert name in classes
    assert {"plan", "farthest_point_sample"} <= set(functions)
    if _core.HAVE_CASCADE:
        assert {"CascadeResult", "PlannerCall", "CascadeStats", "ModelInfo"} <= set(classes)


def test_the_stub_carries_argument_names_and_result_types(stub):
    classes, functions = _top_level(stub)
    plan = functions["plan"]
    assert [a.arg for a in plan.args.args] == ["robot", "points", "start", "goal", "seed", "settings"]
    assert ast.unparse(plan.returns) == "ScenePlanResult"
    ik_batch = next(
        f for f in classes["RobotModel"].body if isinstance(f, ast.FunctionDef) and f.name == "ik_batch"
    )
    assert ast.unparse(ik_batch.returns) == "IkBatchResult"
    fields = {f.name for f in classes["SceneSettings"].body if isinstance(f, ast.FunctionDef)}
    assert {"resolution_m", "table_plane", "distance_field_margin_m", "distance_field_max_cells"} <= fields
    # Only property setters take positional-only `argN` parameters; every function and method names its arguments.
    for node in ast.walk(stub):
        if isinstance(node, ast.FunctionDef) and not any(
            ast.unparse(d).endswith(".setter") for d in node.decorator_list
        ):
            unnamed = [a.arg for a in node.args.args if a.arg.startswith("arg")]
            assert not unnamed, f"{node.name} (line {node.lineno}) has unnamed arguments {unnamed}"


def test_the_package_is_marked_typed():
    assert (pathlib.Path(mofeas.__file__).parent / "py.typed").is_file()
