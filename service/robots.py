"""Robot lookup for the service: built-in robots by name, inline URDF (cached by content).

Thin layer over :mod:`solvers.kinematics.model`: one immutable model per robot per process;
URDF documents are parsed once per distinct text (small LRU), since a cell controller sends
the same URDF with every request.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict

from solvers.kinematics import model as kinematics

_URDF_CACHE_SIZE = 16
_urdf_cache: OrderedDict[str, object] = OrderedDict()
_lock = threading.Lock()


def builtin() -> dict:
    """Name -> RobotModel of the built-in robots; empty while the kinematics are missing."""
    try:
        return dict(kinematics.builtin_robots())
    except NotImplementedError:
        return {}


def from_urdf(text: str):
    """The model of a URDF document; raises ``kinematics.UrdfError`` when malformed."""
    key = hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()
    with _lock:
        cached = _urdf_cache.get(key)
        if cached is not None:
            _urdf_cache.move_to_end(key)
            return cached
    robot = kinematics.load_urdf(text)
    with _lock:
        _urdf_cache[key] = robot
        while len(_urdf_cache) > _URDF_CACHE_SIZE:
            _urdf_cache.popitem(last=False)
    return robot
