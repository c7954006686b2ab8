import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fgsar.models import earth

ROUND_TRIP_POS_TOL_M = 1e-3
ROUND_TRIP_ANGLE_TOL_RAD = 1e-10
GRAVITY_TOL_MPS2 = 1e-8


@settings(max_examples=400, deadline=None)
@given(
    lat_deg=st.floats(-90.0, 90.0),
    lon_deg=st.floats(-180.0, 180.0),
    h_m=st.floats(-1000.0, 100e3),
)
def test_geodetic_ecef_round_trip(lat_deg, lon_deg, h_m):
    lla = np.array([np.radians(lat_deg), np.radians(lon_deg), h_m])
    r = earth.geodetic_to_ecef(lla)
    back = earth.ecef_to_geodetic(r)
    assert abs(back[0] - lla[0]) < ROUND_TRIP_ANGLE_TOL_RAD
    assert abs(back[2] - lla[2]) < ROUND_TRIP_POS_TOL_M
    # Longitude is undefined at the poles; compare positions instead.
    assert np.linalg.norm(earth.geodetic_to_ecef(back) - r) < ROUND_TRIP_POS_TOL_M
    if abs(lat_deg) < 89.999:
        dlon = np.angle(np.exp(1j * (back[1] - lla[1])))
        assert abs(dlon) < ROUND_TRIP_ANGLE_TOL_RAD


def test_round_trip_exactly_at_poles_and_vectorized():
    lla = np.array([[np.pi / 2, 0.0, 100e3], [-np.pi / 2, 0.0, -1000.0], [0.0, np.pi, 0.0]])
    back = earth.ecef_to_geodetic(earth.geodetic_to_ecef(lla))
    np.testing.assert_allclose(back[:, 0], lla[:, 0], atol=ROUND_TRIP_ANGLE_TOL_RAD)
    np.testing.assert_allclose(back[:, 2], lla[:, 2], atol=ROUND_TRIP_POS_TOL_M)
    assert back.shape == (3, 3)


def test_geodetic_to_ecef_published_example():
    # EPSG Guidance Note 7-2, method 9602/9603 worked example: WGS 84
    # 53 deg 48' 33.82" N, 2 deg 07' 46.38" E, h = 73.0 m ->
    # X = 3771793.97 m, Y = 140253.34 m, Z = 5124304.35 m.
    lla = [np.radians(53 + 48 / 60 + 33.82 / 3600), np.radians(2 + 7 / 60 + 46.38 / 3600), 73.0]
    np.testing.assert_allclose(
        earth.geodetic_to_ecef(lla), [3771793.97, 140253.34, 5124304.35], atol=0.006
    )


def test_normal_gravity_equator_and_poles():
    assert abs(earth.normal_gravity(0.0) - 9.7803253359) < GRAVITY_TOL_MPS2
    assert abs(earth.normal_gravity(np.pi / 2) - 9.8321849378) < GRAVITY_TOL_MPS2
    assert abs(earth.normal_gravity(-np.pi / 2) - 9.8321849378) < GRAVITY_TOL_MPS2


def test_normal_gravity_free_air_gradient():
    # About -3.086e-6 s^-2 near the surface (the free-air gradient).
    grad = (earth.normal_gravity(0.7, 100.0) - earth.normal_gravity(0.7, 0.0)) / 100.0
    assert -3.10e-6 < grad < -3.07e-6


def test_j2_gravity_agrees_with_normal_gravity():
    # Two independent models: J2 gravitation plus centrifugal against Somigliana.
    # They differ by the truncation of the field at J2 (a few 1e-5 m/s^2 at most
    # below 20 km), far above any numerical error.
    lat = np.radians(np.linspace(-90, 90, 37))
    for h in (0.0, 20e3):
        lla = np.stack([lat, np.zeros_like(lat), np.full_like(lat, h)], axis=-1)
        g_n = earth.gravity_ned(lla)
        assert np.all(np.abs(np.linalg.norm(g_n, axis=-1) - earth.normal_gravity(lat, h)) < 2e-4)
        # Gravity points down to within the small deflection of the J2 field.
        assert np.all(np.abs(g_n[:, :2]) < 1e-4 * np.linalg.norm(g_n, axis=-1)[:, None])


def test_ned_matrix_columns_are_position_derivatives():
    lat, lon, h = 0.6, -2.0, 5000.0
    r_n_m, r_e_m = earth.radii_of_curvature(lat)
    c = earth.ned_to_ecef_matrix(lat, lon)
    np.testing.assert_allclose(c @ c.T, np.eye(3), atol=1e-15)
    step = 1e-6
    d_north = (earth.geodetic_to_ecef([lat + step, lon, h]) - earth.geodetic_to_ecef([lat - step, lon, h])) / (2 * step)
    d_east = (earth.geodetic_to_ecef([lat, lon + step, h]) - earth.geodetic_to_ecef([lat, lon - step, h])) / (2 * step)
    d_up = earth.geodetic_to_ecef([lat, lon, h + 1.0]) - earth.geodetic_to_ecef([lat, lon, h - 1.0])
    np.testing.assert_allclose(d_north / (r_n_m + h), c[:, 0], atol=1e-8)
    np.testing.assert_allclose(d_east / ((r_e_m + h) * np.cos(lat)), c[:, 1], atol=1e-8)
    np.testing.assert_allclose(-d_up / 2.0, c[:, 2], atol=1e-8)


def test_transport_and_earth_rate():
    lat = 0.6
    w = earth.earth_rate_ned(lat)
    np.testing.assert_allclose(earth.ned_to_ecef_matrix(lat, 1.0) @ w, earth.OMEGA_IE_E, atol=1e-18)
    r_n_m, _ = earth.radii_of_curvature(lat)
    rho = earth.transport_rate_ned(lat, 1000.0, [100.0, 0.0, 0.0])
    np.testing.assert_allclose(rho, [0.0, -100.0 / (r_n_m + 1000.0), 0.0])
