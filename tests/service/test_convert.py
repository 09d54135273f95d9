"""Wire encoding of the service: the fast sample encoder against the protobuf library.

Oracle: the protobuf library's own serialisation of the same TrajectoryPoint messages.
"""

from __future__ import annotations

import numpy as np
import pytest
from google.protobuf import duration_pb2
from isochron.v1 import isochron_pb2 as pb

from service.convert import encode_sample_points


@pytest.mark.parametrize("dof", [1, 6, 16, 64])
def test_fast_sample_encoding_equals_the_protobuf_library(dof):
    rng = np.random.default_rng(dof)
    m = 37
    q, v, a = (rng.normal(size=(m, dof)) * 10.0 ** rng.integers(-300, 300, (m, dof))
               for _ in range(3))
    q[0, 0], v[1, 0] = -0.0, 0.0  # signed zero travels as written
    ns = [0, 1, 999_999_999, 1_000_000_000, 60_000_000_000, 2**40 + 7] + list(
        rng.integers(0, 10**12, m - 6))
    expected = pb.SampleResponse()
    for i in range(m):
        expected.points.add(positions=q[i], velocities=v[i], accelerations=a[i],
                            time_from_start=duration_pb2.Duration(
                                seconds=int(ns[i]) // 10**9, nanos=int(ns[i]) % 10**9))
    raw = encode_sample_points([int(x) for x in ns], q, v, a)
    assert raw == expected.SerializeToString()
    parsed = pb.SampleResponse.FromString(raw)
    np.testing.assert_array_equal(np.array([p.positions for p in parsed.points]), q)
    assert parsed.points[0].HasField("time_from_start")
