import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fgsar.models.attitude import dcm_to_euler, euler_to_dcm


@settings(max_examples=200, deadline=None)
@given(
    roll=st.floats(-np.pi, np.pi),
    pitch=st.floats(-1.5, 1.5),
    heading=st.floats(-np.pi, np.pi),
)
def test_euler_dcm_matches_scipy_and_round_trips(roll, pitch, heading):
    c = euler_to_dcm(roll, pitch, heading)
    ref = Rotation.from_euler("ZYX", [heading, pitch, roll]).as_matrix()
    np.testing.assert_allclose(c, ref, atol=1e-14)
    back = dcm_to_euler(c)
    np.testing.assert_allclose(euler_to_dcm(*back), c, atol=1e-12)
