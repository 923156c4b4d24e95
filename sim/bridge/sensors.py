"""Sensors made from the plant's ground truth: specific force, body rates, magnetic field, pressure, noise.

Frames as everywhere in perimeter-sim: local NED about home, body FRD, quaternion [w, x, y, z] rotating
body into NED. An accelerometer measures specific force, the kinematic acceleration less gravity, in the
body frame: at rest and level it reads (0, 0, -9.80665) m/s^2.

Magnetic field: a centred dipole (the geomagnetic field's first term) about the geographic pole, with a
declination the firmware is told (PX4: ``EKF2_MAG_DECL``, default 0): inclination atan(2 tan(lat)),
strength B0 sqrt(1 + 3 sin^2(lat)) with B0 = 0.3 G. That is within about 0.15 G and 15 deg of the WMM at
mid latitudes (Canberra -35 deg: 0.42 G, -55 deg; WMM 0.58 G, -66 deg), which the firmware's consistency
checks accept; no model table is needed. Pressure: the ISA troposphere.

Noise: Gaussian, independent per axis and sample, from one seeded generator (:class:`NoiseSource`): the
same seed gives the same noise, so runs stay repeatable. Zero noise draws nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from sim.vehicle import VehicleState

__all__ = [
    "GRAVITY_MPS2",
    "MagneticField",
    "NoiseSource",
    "SensorNoise",
    "body_from_ned",
    "isa_pressure_hpa",
    "isa_temperature_c",
    "specific_force_frd",
]

GRAVITY_MPS2 = 9.80665
DIPOLE_EQUATOR_GAUSS = 0.3


def body_from_ned(
    q_wxyz: tuple[float, float, float, float], v_ned: tuple[float, float, float]
) -> list[float]:
    """``R(q)^T v``: a NED vector in the body frame (q rotates body FRD into NED)."""
    w, x, y, z = q_wxyz
    a, b, c = v_ned
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r01 = 2.0 * (x * y - w * z)
    r02 = 2.0 * (x * z + w * y)
    r10 = 2.0 * (x * y + w * z)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    r12 = 2.0 * (y * z - w * x)
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    return [r00 * a + r10 * b + r20 * c, r01 * a + r11 * b + r21 * c, r02 * a + r12 * b + r22 * c]


def specific_force_frd(state: VehicleState) -> list[float]:
    """What an ideal accelerometer reads (m/s^2, body FRD): R^T (a - g e3)."""
    a = state.acc_ned_mps2.tolist()
    q = state.quat_wxyz.tolist()
    return body_from_ned((q[0], q[1], q[2], q[3]), (a[0], a[1], a[2] - GRAVITY_MPS2))


@dataclass(frozen=True, slots=True)
class MagneticField:
    """The earth's field at home (gauss, NED), as the dipole of the module docstring gives it."""

    north_gauss: float
    east_gauss: float
    down_gauss: float

    @classmethod
    def dipole(cls, lat_deg: float, declination_deg: float = 0.0) -> MagneticField:
        """The centred dipole's field at latitude ``lat_deg``, turned by ``declination_deg`` (east positive)."""
        lat = math.radians(lat_deg)
        incl = math.atan(2.0 * math.tan(lat))
        strength = DIPOLE_EQUATOR_GAUSS * math.sqrt(1.0 + 3.0 * math.sin(lat) ** 2)
        d = math.radians(declination_deg)
        h = strength * math.cos(incl)
        return cls(h * math.cos(d), h * math.sin(d), strength * math.sin(incl))

    def body(self, q_wxyz: tuple[float, float, float, float]) -> list[float]:
        """The field in the body frame (gauss, FRD)."""
        return body_from_ned(q_wxyz, (self.north_gauss, self.east_gauss, self.down_gauss))


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """Static pressure (hPa) of the ISA troposphere at ``alt_amsl_m`` (m)."""
    return float(1013.25 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588)


def isa_temperature_c(alt_amsl_m: float) -> float:
    """Temperature (deg C) of the ISA troposphere at ``alt_amsl_m`` (m)."""
    return 15.0 - 0.0065 * alt_amsl_m


@dataclass(frozen=True, slots=True)
class SensorNoise:
    """Standard deviations of the sensors' Gaussian noise (0: none). Units in the names."""

    accel_mps2: float = 0.0
    gyro_radps: float = 0.0
    mag_gauss: float = 0.0
    baro_hpa: float = 0.0
    gps_m: float = 0.0

    def __post_init__(self) -> None:
        """Each finite and >= 0."""
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"sensor noise {f.name} = {v!r}: accepted a finite number >= 0")

    @classmethod
    def parse(cls, text: str, base: SensorNoise | None = None) -> SensorNoise:
        """``accel=0.02,gyro=0.002,mag=0.001,baro=0.002,gps=0`` (any subset; the rest from ``base``)."""
        names = {f.name.split("_")[0]: f.name for f in fields(cls)}
        values = {f.name: getattr(base or cls(), f.name) for f in fields(cls)}
        for item in filter(None, (p.strip() for p in text.split(","))):
            key, sep, value = item.partition("=")
            if not sep or key.strip() not in names:
                raise ValueError(f"sensor noise {item!r}: accepted {', '.join(k + '=STD' for k in names)}")
            try:
                values[names[key.strip()]] = float(value)
            except ValueError:
                raise ValueError(f"sensor noise {item!r}: the standard deviation must be a number") from None
        return cls(**values)

    def describe(self) -> str:
        """``accel=0.02,gyro=0.002,...`` (the form :meth:`parse` takes)."""
        return ",".join(f"{f.name.split('_')[0]}={getattr(self, f.name):g}" for f in fields(self))


class NoiseSource:
    """The sensors' noise, drawn from one generator seeded once (the same seed, the same noise)."""

    def __init__(self, noise: SensorNoise, seed: int) -> None:
        """``seed``: the physics process's seed (``--seed``)."""
        self.noise = noise
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    def reset(self) -> None:
        """The stream from its seed again (a firmware restarted)."""
        self._rng = np.random.default_rng(self.seed)

    def add(self, values: list[float], std: float) -> list[float]:
        """``values`` plus independent noise of standard deviation ``std`` (unchanged when 0)."""
        if std <= 0.0:
            return values
        draws = self._rng.normal(0.0, std, len(values)).tolist()
        return [v + d for v, d in zip(values, draws, strict=True)]
