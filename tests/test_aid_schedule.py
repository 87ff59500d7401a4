"""Which rows the aids give when: the fix schedule and the rows the coarse filter judges by.

The schedule is every aid on its own grid k / rate, outside the outages that remove it; the
coarse filter that judges the pieces takes, per stretch, the rows of the aids that fix at least
once inside it. A stretch whose middle falls in an outage still has the fixes before and after
the outage (judged as unaided, its pieces would be accepted with errors the tolerance forbids).
"""

from __future__ import annotations

import numpy as np

from budget.engine.analysis import build_model, nominal_trajectory
from budget.model.aiding import measurements
from budget.spec.loader import parse_spec

CAR = {"mission": {"duration": "2 min", "output_step": "1 s",
                   "start": {"latitude": "50 deg", "longitude": "30 deg", "altitude": "100 m"},
                   "segments": [{"duration": "2 min", "speed": "10 m/s", "heading": "0 deg",
                                 "attitude": "level"}]},
       "imu": {"preset": "industrial", "mechanisation": "strapdown"},
       "alignment": {"tilt": "0.2 deg", "azimuth": "1 deg", "position": "1 m"},
       "vertical": {"mode": "reference"},
       "aiding": {"rate": "1 Hz", "position": "2 m",
                  "odometer": {"rate": "10 Hz", "sigma": "0.05 m/s"},
                  "outages": [{"start": "40 s", "duration": "20 s"},
                              {"start": "45 s", "duration": "5 s", "aids": ["odometer"]}]}}


def car():
    spec = parse_spec(CAR, "car.toml")
    return measurements(build_model(spec, nominal_trajectory(spec)), spec.aiding)


def test_each_aid_on_its_own_grid_outside_its_outages():
    aided = car()
    gnss = [k for k, row in enumerate(aided.rows) if row.kind == "gnss"]
    odometer = [row.name for row in aided.rows].index("odometer")
    by_gnss = aided.fixes[aided.taken[:, gnss].all(axis=1)]
    by_odometer = aided.fixes[aided.taken[:, odometer]]
    np.testing.assert_allclose(by_gnss, [t for t in range(120) if not 40 <= t < 60])
    expected = [k / 10 for k in range(1200) if not 45 <= k / 10 < 50]
    np.testing.assert_allclose(by_odometer, expected, rtol=0, atol=1e-12)
    assert len(aided.fixes) == len(expected)          # every fix instant has the odometer


def test_a_stretch_judged_with_the_aids_that_fix_inside_it():
    aided = car()
    gnss = [k for k, row in enumerate(aided.rows) if row.kind == "gnss"]
    odometer = [row.name for row in aided.rows].index("odometer")
    bounds = np.array([[30.0, 65.0],     # middle 47.5 s in both outages, fixes on either side
                       [41.0, 59.0],     # inside the GNSS outage: the odometer only
                       [45.5, 49.5],     # inside both outages: nothing
                       [0.05, 0.95]])    # between two GNSS fixes, odometer fixes inside
    H = aided.stretch_H(bounds)
    fixing = np.abs(H).sum(axis=2) > 0
    assert fixing[0, gnss].all() and fixing[0, odometer]
    assert not fixing[1, gnss].any() and fixing[1, odometer]
    assert not fixing[2].any()
    assert not fixing[3, gnss].any() and fixing[3, odometer]
    np.testing.assert_array_equal(H[0], aided.H_series(np.array([47.5]))[0])
