"""The methods a request asks for and their options, checked against the registry."""

from __future__ import annotations

import math

from isochron.v1 import isochron_pb2 as pb

from service import errors
from service.config import ServerConfig
from service.errors import shown as _q
from service.validate.fields import Collector, fmt
from solvers.methods import METHODS


def methods_and_options(bad: Collector, req: pb.PlanRequest, config: ServerConfig,
                        prefix: str) -> tuple[list[str], dict[str, dict[str, float]]]:
    names: list[str] = []
    seen: set[str] = set()
    known = ", ".join(METHODS)
    for i, name in enumerate(req.methods):
        path = f"{prefix}methods[{i}]"
        if name not in METHODS:
            bad.add(errors.UNKNOWN_METHOD, path, f"unknown method {_q(name)} (known: {known})")
        elif name in seen:
            bad.add(errors.DUPLICATE_METHOD, path, f"method {_q(name)} is listed twice")
        else:
            seen.add(name)
            names.append(name)
    options: dict[str, dict[str, float]] = {}
    for method_name in sorted(req.method_options):
        path = f'{prefix}method_options["{errors.clip(method_name, errors.MAX_SHOWN)}"]'
        method = METHODS.get(method_name)
        if method is None:
            bad.add(errors.UNKNOWN_METHOD, path,
                    f"options for unknown method {_q(method_name)} (known: {known})")
            continue
        allowed = {o.name for o in method.options}
        values = {}
        for option_name, value in sorted(req.method_options[method_name].values.items()):
            opath = f'{path}.values["{errors.clip(option_name, errors.MAX_SHOWN)}"]'
            if option_name not in allowed:
                listed = ", ".join(sorted(allowed)) or "none"
                bad.add(errors.UNKNOWN_OPTION, opath,
                        f"unknown option {_q(option_name)} of method {_q(method_name)} "
                        f"(its options: {listed})")
            elif not math.isfinite(value):
                bad.add(errors.INVALID_NUMBER, opath, f"must be finite, got {fmt(value)}")
            elif (problem := _option_domain(method.options, option_name, value)):
                bad.add(errors.INVALID_OPTION, opath, problem)
            elif "grid" in option_name and value > config.max_grid_points:
                bad.add(errors.REQUEST_TOO_LARGE, opath,
                        f"{fmt(value)} grid points is over the cap of "
                        f"{config.max_grid_points}")
            else:
                values[option_name] = float(value)
        options[method_name] = values
    return names, options


def _option_domain(options, name: str, value: float) -> str:
    """What is wrong with ``value`` for option ``name``, read from the option's metadata
    (empty when nothing): a count (``*_points``, ``steps``) is a whole number >= 0; an
    option with a unit and a positive default (a tolerance, a step) is positive."""
    option = next(o for o in options if o.name == name)
    if name.endswith("points") or name.endswith("steps"):
        if value < 0 or value != math.floor(value):
            return f"a count: must be a whole number >= 0, got {fmt(value)}"
    elif option.unit and option.default > 0 and value <= 0:
        return f"must be positive ({option.unit}), got {fmt(value)}"
    return ""
