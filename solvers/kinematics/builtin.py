"""The built-in robots: robots/*.urdf with the metadata of robots/robots.yaml.

Loaded once per process (thread-safe); ``$ISOCHRON_ROBOTS_DIR`` overrides the directory.
These are the only files the kinematics package ever opens, at start-up, never on behalf of
a request.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

from solvers.kinematics.loader import load_urdf
from solvers.kinematics.robot import RobotModel


def robots_dir() -> Path:
    """Directory of the built-in URDFs: $ISOCHRON_ROBOTS_DIR, else <repo>/robots."""
    env = os.environ.get("ISOCHRON_ROBOTS_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "robots"


_BUILTIN: dict[str, RobotModel] | None = None
_BUILTIN_LOCK = threading.Lock()


def _load_builtin(directory: Path) -> dict[str, RobotModel]:
    import yaml

    if not directory.is_dir():
        raise FileNotFoundError(f"built-in robots directory {directory} does not exist "
                                "(set ISOCHRON_ROBOTS_DIR)")
    meta_path = directory / "robots.yaml"
    meta = yaml.safe_load(meta_path.read_text()) if meta_path.exists() else {}
    out: dict[str, RobotModel] = {}
    for path in sorted(directory.glob("*.urdf")):
        name = path.stem
        m = (meta or {}).get(name, {}) or {}
        out[name] = load_urdf(
            path.read_text(), name, description=m.get("description", ""),
            tool_frame=m.get("tool_frame"), max_acceleration=m.get("max_acceleration"),
            max_jerk=m.get("max_jerk"), task=m.get("task"), branches=m.get("branches"),
            home=m.get("home"),
        )
    return out


def builtin_robots() -> dict[str, RobotModel]:
    """The built-in robots by name (loaded once per process from robots/*.urdf)."""
    global _BUILTIN
    if _BUILTIN is None:
        with _BUILTIN_LOCK:
            if _BUILTIN is None:
                _BUILTIN = _load_builtin(robots_dir())
    return dict(_BUILTIN)


def get_robot(name: str) -> RobotModel:
    """One built-in robot by name; KeyError naming the known robots if unknown."""
    robots = builtin_robots()
    try:
        return robots[name]
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; built-in: {', '.join(sorted(robots))}") from None
