"""Geodetic coordinates and the local ENU frame of a drive.

WGS-84 latitude/longitude/height go to Earth-centred Earth-fixed (ECEF) coordinates through
pyproj (EPSG:4979 -> EPSG:4978), and ECEF to a local East-North-Up frame by the usual
rotation at the origin (e.g. Groves, *Principles of GNSS, Inertial and Multisensor Integrated
Navigation*, 2nd ed., eq. 2.150). Heights are used as given: the GGA altitude is above mean
sea level, and the geoid separation is constant over the few kilometres of a drive, so it
only shifts ``up`` by a constant that cancels in every difference.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Transformer

_TO_ECEF = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
_FROM_ECEF = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)


@dataclass(frozen=True)
class LocalFrame:
    """A local ENU frame with its origin at (lat_deg, lon_deg, alt_m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    @cached_property
    def _origin_ecef(self) -> NDArray[np.float64]:
        x, y, z = _TO_ECEF.transform(self.lon_deg, self.lat_deg, self.alt_m)
        return np.array([x, y, z], dtype=np.float64)

    @cached_property
    def enu_R_ecef(self) -> NDArray[np.float64]:
        """Rotation from ECEF to ENU axes at the origin."""
        lat, lon = np.radians(self.lat_deg), np.radians(self.lon_deg)
        sl, cl, sp, cp = np.sin(lon), np.cos(lon), np.sin(lat), np.cos(lat)
        return np.array(
            [[-sl, cl, 0.0], [-sp * cl, -sp * sl, cp], [cp * cl, cp * sl, sp]], dtype=np.float64
        )

    def to_enu(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_m: ArrayLike
    ) -> NDArray[np.float64]:
        """Geodetic (degrees, metres) to ENU metres, shape (N, 3) (or (3,) for scalars)."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        x, y, z = _TO_ECEF.transform(
            np.asarray(lon_deg, dtype=np.float64), lat, np.asarray(alt_m, dtype=np.float64)
        )
        d = np.stack([x, y, z], axis=-1) - self._origin_ecef
        out: NDArray[np.float64] = d @ self.enu_R_ecef.T
        return out

    def to_geodetic(
        self, enu_m: ArrayLike
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """ENU metres (N, 3) to (lat_deg, lon_deg, alt_m)."""
        enu = np.asarray(enu_m, dtype=np.float64)
        ecef = enu @ self.enu_R_ecef + self._origin_ecef
        lon, lat, alt = _FROM_ECEF.transform(ecef[..., 0], ecef[..., 1], ecef[..., 2])
        return (
            np.asarray(lat, dtype=np.float64),
            np.asarray(lon, dtype=np.float64),
            np.asarray(alt, dtype=np.float64),
        )
