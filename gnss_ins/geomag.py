"""The Earth's magnetic field for a place and date: the World Magnetic Model.

Uses pygeomag (a pure-Python port of NOAA's WMM, coefficient files 2010-2025 shipped with
it), picking the model epoch that covers the date. The WMM gives the field in the local
geodetic frame as (X north, Y east, Z down) in nT; we return it in ENU, tesla, with the
declination (east positive: true heading = magnetic heading + declination).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, datetime
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from pygeomag import GeoMag

from gnss_ins.errors import ConfigError

_MODELS = (
    (2025.0, "wmm/WMM_2025.COF"),
    (2020.0, "wmm/WMM_2020.COF"),
    (2015.0, "wmm/WMM_2015v2.COF"),
    (2010.0, "wmm/WMM_2010.COF"),
)


@dataclass(frozen=True)
class EarthField:
    """The main field at one place and date."""

    enu_t: NDArray[np.float64]  # (3,) east, north, up, tesla
    declination_deg: float  # east positive
    inclination_deg: float  # down positive
    model: str

    @property
    def total_t(self) -> float:
        return float(np.linalg.norm(self.enu_t))


def decimal_year(when: date | datetime) -> float:
    """The date as a decimal year (2024-03-24 -> 2024.23)."""
    d = when.date() if isinstance(when, datetime) else when
    start = date(d.year, 1, 1)
    days = (date(d.year + 1, 1, 1) - start).days
    return d.year + (d - start).days / days


@lru_cache(maxsize=8)
def _geomag(path: str) -> GeoMag:
    return GeoMag(coefficients_file=path)


def earth_field(lat_deg: float, lon_deg: float, alt_m: float, when: date | datetime) -> EarthField:
    """The WMM field at (lat, lon, height above the ellipsoid) on the given date.

    Raises:
        ConfigError: the date is outside 2010-2030 (no model covers it).
    """
    year = decimal_year(when)
    path = next((p for epoch, p in _MODELS if epoch <= year < epoch + 5.0), None)
    if path is None:
        raise ConfigError(
            f"no World Magnetic Model covers {when} (models 2010-2030); give a date in that range"
        )
    r = _geomag(path).calculate(glat=lat_deg, glon=lon_deg, alt=alt_m / 1000.0, time=year)
    enu = np.array([r.y, r.x, -r.z], dtype=np.float64) * 1e-9
    return EarthField(enu, float(r.d), float(r.i), path.split("/")[-1])
