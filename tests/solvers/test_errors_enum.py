"""The failure reasons are one enumeration; SolverError takes its addressing up front."""

import ast
from pathlib import Path

import pytest

from service import errors as service_errors
from solvers.errors import Reason, SolverError
from solvers.problem import SolverError as ReExported


def test_positional_form_and_the_re_export_still_work():
    err = ReExported("INFEASIBLE", "no way")
    assert ReExported is SolverError
    assert err.reason is Reason.INFEASIBLE and err.reason == "INFEASIBLE"
    assert err.message == "no way" and str(err) == "no way"
    assert err.field is None and err.index is None and not err.not_applicable


def test_field_path_and_waypoint_index_are_constructor_arguments():
    err = SolverError(Reason.UNREACHABLE_POSE, "far", index=3,
                      field="cartesian_waypoints.points[3]")
    assert (err.index, err.field) == (3, "cartesian_waypoints.points[3]")


def test_missing_limit_has_one_spelling_shared_with_the_service():
    assert Reason.MISSING_LIMIT == service_errors.MISSING_LIMIT == "MISSING_LIMIT"
    assert Reason.INVALID_OPTION == service_errors.INVALID_OPTION == "INVALID_OPTION"
    with pytest.raises(ValueError):  # the spelling that once disagreed is not a reason
        SolverError("MISSING_LIMITS", "x")


def test_an_unknown_reason_is_refused():
    with pytest.raises(ValueError):
        SolverError("SOMETHING_ELSE", "x")


def test_the_wire_values_are_the_member_names():
    assert all(r.value == r.name for r in Reason)


SOLVERS = Path(__file__).resolve().parents[2] / "solvers"
#: the error classes of solvers/ whose first argument is a reason
_RAISERS = {"SolverError", "PathTrackingError", "_TrackFailure"}


def _calls(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(
                f, ast.Attribute) else None
            yield name, node


def test_solvers_name_every_reason_by_its_member():
    """Read from the source of every module of solvers/: no error is built with a string
    literal for its reason (``SolverError("INFEASIBLE", ...)``), and no error's field path
    or waypoint index is set after it is built (``err.index = k``)."""
    literal, assigned, seen = [], [], 0
    for path in sorted(SOLVERS.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        where = path.relative_to(SOLVERS.parent)
        for name, call in _calls(tree):
            is_super = (name == "__init__" and isinstance(call.func, ast.Attribute)
                        and isinstance(call.func.value, ast.Call)
                        and getattr(call.func.value.func, "id", "") == "super")
            if (name in _RAISERS or is_super) and call.args:
                seen += 1
                first = call.args[0]
                if isinstance(first, ast.Constant) and isinstance(first.value, str):
                    if name in _RAISERS or first.value.isupper():
                        literal.append(f"{where}:{call.lineno}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign | ast.AugAssign):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for t in targets:
                    if (isinstance(t, ast.Attribute) and t.attr in ("index", "field")
                            and not (isinstance(t.value, ast.Name) and t.value.id == "self")):
                        assigned.append(f"{where}:{node.lineno}")
    assert seen > 40  # the scan finds the raises (it would pass vacuously otherwise)
    assert not literal, literal
    assert not assigned, assigned
