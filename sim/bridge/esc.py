"""Motor outputs of a firmware -> the plant's commands: the ESCs and wheels, as the firmware's thrust model assumes.

Quadrotor (rotor speeds, rad/s, the plant's numbering 0 front-right CCW, 1 back-left CCW, 2 front-left CW,
3 back-right CW, which is ArduPilot's quad-X servo 1..4 and PX4's motor 1..4: no reordering):

- ArduPilot PWM (``AP_MotorsMulticopter``: PWM = PWM_MIN + (PWM_MAX - PWM_MIN) (SPIN_MIN + (SPIN_MAX -
  SPIN_MIN) r), thrust fraction t = (1 - e) r + e r^2 with e = MOT_THST_EXPO): the inverse, as ArduPilot's own
  SITL motor (``SIM_Motor.cpp``) does: c = (pwm - pwm_lo) / (pwm_hi - pwm_lo) clamped to [0, 1], then the
  rotor speed whose thrust fraction k_f w^2 / (k_f w_max^2) is (1 - e) c + e c^2. At PWM_MIN or below
  (disarmed, shut down) the rotor is commanded to stop; armed, never below the airframe's idle speed.
- PX4 normalised controls x in [0, 1] (HIL_ACTUATOR_CONTROLS, ``FunctionMotors``: rel. thrust = f x^2 +
  (1 - f) x with f = THR_MDL_FAC): w = w_max sqrt(f x^2 + (1 - f) x) when armed, 0 disarmed.

Rover (speed m/s and turn rate rad/s, positive clockwise seen from above = positive NED yaw rate): a skid
steer with normalised wheel throttles L, R in [-1, 1]: v = V (L + R) / 2, r = (V / track) (L - R), V the
speed at full throttle and track the virtual wheel track. ArduRover skid steering sends ThrottleLeft /
ThrottleRight (SERVOn_FUNCTION 73 / 74) as PWM, trim 1500 +- 500; PX4's differential rover sends its right
and left motor in [-1, 1].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = [
    "ArduPilotQuadEsc",
    "EscError",
    "Px4QuadEsc",
    "SkidSteer",
    "ardupilot_rover_channels",
]

ROVER_THROTTLE_LEFT = 73  # ArduPilot SERVOn_FUNCTION ThrottleLeft
ROVER_THROTTLE_RIGHT = 74  # ThrottleRight


class EscError(ValueError):
    """ESC or wheel constants that cannot describe a motor; names the parameter and what is accepted."""


def _check(name: str, value: float, lo: float, hi: float) -> float:
    if not (math.isfinite(value) and lo <= value <= hi):
        raise EscError(f"{name} = {value!r}: accepted [{lo:g}, {hi:g}]")
    return float(value)


@dataclass(frozen=True, slots=True)
class ArduPilotQuadEsc:
    """ArduCopter PWM -> rotor speed commands (module docstring); constants as the firmware's MOT_* say."""

    pwm_min_us: float
    pwm_max_us: float
    spin_min: float
    spin_max: float
    expo: float
    rotor_min_radps: float
    rotor_max_radps: float

    @classmethod
    def from_params(
        cls, params: Mapping[str, float], rotor_min_radps: float, rotor_max_radps: float
    ) -> ArduPilotQuadEsc:
        """From the firmware's parameters (ArduPilot's defaults where a name is missing; PWM 0 = 1000-2000)."""
        pwm_min = params.get("MOT_PWM_MIN", 0.0) or 1000.0
        pwm_max = params.get("MOT_PWM_MAX", 0.0) or 2000.0
        esc = cls(
            _check("MOT_PWM_MIN", pwm_min, 500.0, 2500.0),
            _check("MOT_PWM_MAX", pwm_max, 500.0, 2500.0),
            _check("MOT_SPIN_MIN", params.get("MOT_SPIN_MIN", 0.15), 0.0, 1.0),
            _check("MOT_SPIN_MAX", params.get("MOT_SPIN_MAX", 0.95), 0.0, 1.0),
            _check("MOT_THST_EXPO", params.get("MOT_THST_EXPO", 0.65), -1.0, 1.0),
            rotor_min_radps,
            rotor_max_radps,
        )
        if not (esc.pwm_min_us < esc.pwm_max_us and esc.spin_min < esc.spin_max):
            raise EscError(
                f"MOT_PWM_MIN {pwm_min:g} / MAX {pwm_max:g}, MOT_SPIN_MIN {esc.spin_min:g} / MAX "
                f"{esc.spin_max:g}: accepted MIN < MAX"
            )
        return esc

    def rotor_cmd(self, pwm_us: Sequence[int]) -> list[float]:
        """The four rotor speed commands (rad/s) of servo outputs 1..4 (µs)."""
        lo_pwm = self.pwm_min_us
        span = self.pwm_max_us - lo_pwm
        lo = lo_pwm + self.spin_min * span
        width = (self.spin_max - self.spin_min) * span
        e = self.expo
        w_min, w_max = self.rotor_min_radps, self.rotor_max_radps
        sqrt = math.sqrt
        out = []
        for pwm in pwm_us[:4]:
            if pwm <= lo_pwm:
                out.append(0.0)  # disarmed or shut down: the rotor stops
                continue
            c = min(max((pwm - lo) / width, 0.0), 1.0)
            w = w_max * c if e == 1.0 else w_max * sqrt(max((1.0 - e) * c + e * c * c, 0.0))
            out.append(w if w > w_min else w_min)
        return out

    def pwm_for_thrust_fraction(self, t: float) -> float:
        """The PWM (µs) the firmware sends for a thrust fraction ``t`` in [0, 1] (its forward model)."""
        e = self.expo
        r = t if abs(e) < 1e-9 else ((e - 1.0) + math.sqrt((1.0 - e) ** 2 + 4.0 * e * t)) / (2.0 * e)
        a = self.spin_min + (self.spin_max - self.spin_min) * r
        return self.pwm_min_us + (self.pwm_max_us - self.pwm_min_us) * a


@dataclass(frozen=True, slots=True)
class Px4QuadEsc:
    """PX4 normalised motor controls -> rotor speed commands (module docstring)."""

    thrust_model_factor: float  # THR_MDL_FAC
    rotor_min_radps: float
    rotor_max_radps: float

    @classmethod
    def from_params(
        cls, params: Mapping[str, float], rotor_min_radps: float, rotor_max_radps: float
    ) -> Px4QuadEsc:
        """From the airframe's parameters (THR_MDL_FAC, PX4's default 0 where missing)."""
        return cls(
            _check("THR_MDL_FAC", params.get("THR_MDL_FAC", 0.0), 0.0, 1.0), rotor_min_radps, rotor_max_radps
        )

    def rotor_cmd(self, controls: Sequence[float], armed: bool) -> list[float]:
        """The four rotor speed commands (rad/s) of controls 0..3 (each in [0, 1]); 0 when disarmed."""
        if not armed:
            return [0.0, 0.0, 0.0, 0.0]
        f = self.thrust_model_factor
        w_min, w_max = self.rotor_min_radps, self.rotor_max_radps
        out = [0.0, 0.0, 0.0, 0.0]
        for i in range(4):
            x = min(max(float(controls[i]), 0.0), 1.0)
            out[i] = max(w_min, w_max * math.sqrt(f * x * x + (1.0 - f) * x))
        return out


@dataclass(frozen=True, slots=True)
class SkidSteer:
    """Normalised wheel throttles -> the rover's speed and turn-rate commands (module docstring)."""

    full_speed_mps: float  # V: the speed at full throttle on both sides
    track_m: float  # the (virtual) wheel track: turn rate = V (L - R) / track

    def __post_init__(self) -> None:
        """Positive and finite."""
        _check("full_speed_mps", self.full_speed_mps, 1e-3, 100.0)
        _check("track_m", self.track_m, 1e-3, 100.0)

    def command(self, left: float, right: float) -> tuple[float, float]:
        """``(v_mps, r_radps)`` of the left and right throttles (each clamped to [-1, 1])."""
        lt = min(max(left, -1.0), 1.0)
        rt = min(max(right, -1.0), 1.0)
        v = self.full_speed_mps
        return v * 0.5 * (lt + rt), v * (lt - rt) / self.track_m

    @staticmethod
    def pwm_throttle(pwm_us: int, trim_us: float = 1500.0, half_range_us: float = 500.0) -> float:
        """ArduRover's skid throttle of one PWM output: (pwm - trim) / half range; 0 for "no PWM" (0 µs)."""
        if pwm_us <= 0:
            return 0.0
        return (pwm_us - trim_us) / half_range_us


def ardupilot_rover_channels(params: Mapping[str, float]) -> tuple[int, int]:
    """The servo channel indices (0-based) of ThrottleLeft and ThrottleRight (SERVOn_FUNCTION 73 / 74)."""
    left = right = -1
    for n in range(1, 17):
        function = int(params.get(f"SERVO{n}_FUNCTION", -1))
        if function == ROVER_THROTTLE_LEFT:
            left = n - 1
        elif function == ROVER_THROTTLE_RIGHT:
            right = n - 1
    if left < 0 or right < 0:
        raise EscError(
            "the rover's parameters name no skid steering: accepted SERVOn_FUNCTION 73 (ThrottleLeft) and "
            "74 (ThrottleRight) on two outputs (perimeter-sim's rover turns on the spot)"
        )
    return left, right
