"""The measurement rows of the aids, each the linearisation of what the aid measures.

Every row is the derivative of (what the INS predicts the aid will read) minus (what it reads)
with respect to the error state, computed minus true, at the nominal. With the attitude error
phi (east/north/up; computed C_b^n = (I - [phi x]) C_b^n, ``budget.model.strapdown``), the
velocity error dv and the position error (dlat, dlon, dalt):

- GNSS position of the antenna, r + C_b^n l: the position rows of the model (east = R cos B
  dlon, north = R dlat, up = dalt [m]) plus [(C_b^n l) x] phi, plus C_b^n on the lever-arm
  error states (the assumed arm minus the true one, body axes) [m];
- body velocity v_b = C_n^b v (odometer along x, non-holonomic constraint along y and z):
  C_n^b dv - C_n^b [v x] phi [m/s], plus v_x on the odometer's scale-factor error;
- ZUPT: dv east, north, up [m/s];
- heading: the Euler heading error of a strapdown body (``euler_error_rows``), or the
  platform azimuth [rad].

``tests/test_aid_rows.py`` holds each against the numerical Jacobian of the nonlinear
measurement function.
"""

from __future__ import annotations

import numpy as np

from budget.model.builder import PHI_TO_CORE, VELOCITY_TO_CORE


def skew(vectors: np.ndarray) -> np.ndarray:
    """[v x] of vectors (..., 3): (..., 3, 3) with [v x] u = v x u."""
    x, y, z = np.moveaxis(vectors, -1, 0)
    zero = np.zeros_like(x)
    return np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1),
                     np.stack([-y, x, zero], -1)], -2)


def attitude_columns(rows_phi: np.ndarray, n: int) -> np.ndarray:
    """Rows (N, r, 3) over phi (east, north, up) as rows (N, r, n) over the error state."""
    out = np.zeros((*rows_phi.shape[:-1], n))
    out[..., :9] = rows_phi @ PHI_TO_CORE.T
    return out


def velocity_columns(rows_dv: np.ndarray, n: int) -> np.ndarray:
    """Rows (N, r, 3) over dv (east, north, up) as rows (N, r, n) over the error state."""
    out = np.zeros((*rows_dv.shape[:-1], n))
    out[..., :9] = rows_dv @ VELOCITY_TO_CORE.T
    return out


def antenna_rows(body_to_nav: np.ndarray, arm: np.ndarray, n: int) -> np.ndarray:
    """The lever arm's part of the position rows (N, 3, n) east/north/up: [(C_b^n l) x] phi,
    for an arm ``arm`` (3,) [m] in body axes and C_b^n (N, 3, 3)."""
    return attitude_columns(skew(body_to_nav @ arm), n)


def body_velocity_rows(body_to_nav: np.ndarray, velocity: np.ndarray, axes: list[int],
                       n: int) -> np.ndarray:
    """Rows (N, len(axes), n) of the body velocity components ``axes`` (0 x, 1 y, 2 z):
    C_n^b dv - C_n^b [v x] phi, with C_b^n (N, 3, 3) and the nominal velocity (N, 3) east/
    north/up [m/s]."""
    nav_to_body = np.swapaxes(body_to_nav, 1, 2)[:, axes]               # (N, a, 3)
    return (velocity_columns(nav_to_body, n)
            - attitude_columns(nav_to_body @ skew(velocity), n))


def body_velocity(body_to_nav: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """The nominal velocity in body axes (N, 3) [m/s]."""
    return np.einsum("nji,nj->ni", body_to_nav, velocity)
