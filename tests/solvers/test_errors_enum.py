"""The failure reasons are one enumeration; SolverError takes its addressing up front."""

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
    assert SolverError("MISSING_LIMITS", "x").reason is Reason.MISSING_LIMIT
    assert Reason.MISSING_LIMIT == service_errors.MISSING_LIMIT


def test_an_unknown_reason_is_refused():
    with pytest.raises(ValueError):
        SolverError("SOMETHING_ELSE", "x")


def test_the_wire_values_are_the_member_names():
    assert all(r.value == r.name for r in Reason)
