"""Sensor warm-up after boot: GPS fix, EKF, pre-arm, as ArduCopter SITL shows them.

Measured on ArduCopter SITL (V4.7.0-dev): arming is refused for ~38 s of simulated time after boot
with COMMAND_ACK MAV_RESULT_FAILED and the STATUSTEXTs "Arm: Need Position Estimate" and
"PreArm: Need Position Estimate"; then "Arming motors" and ACCEPTED.  :class:`Warmup` models the
way there, in simulated seconds since boot, as fractions of the warm-up ``W``:

* ``t < 0.15 W``: GPS without a fix, EKF uninitialised, then attitude only (constant-position mode);
* ``0.15 W .. W``: GPS 3D fix, satellites and HDOP improving, EKF variances falling, still no
  absolute horizontal position, so the pre-arm check "Need Position Estimate" fails;
* ``t >= W``: "EKF3 IMU0 is using GPS", every EKF flag good, SYS_STATUS pre-arm health set.
"""

from __future__ import annotations

from dataclasses import dataclass

from .dialect import mavlink2 as m

GPS_AT = 0.15
NEED_POSITION = "Need Position Estimate"
#: ArduCopter repeats failing pre-arm checks every PREARM_DISPLAY_PERIOD = 30 s
PREARM_PERIOD_S = 30.0

_EKF_GOOD = (m.EKF_ATTITUDE | m.EKF_VELOCITY_HORIZ | m.EKF_VELOCITY_VERT | m.EKF_POS_HORIZ_REL
             | m.EKF_POS_HORIZ_ABS | m.EKF_POS_VERT_ABS | m.EKF_PRED_POS_HORIZ_REL | m.EKF_PRED_POS_HORIZ_ABS)
_SENSORS = (m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL | m.MAV_SYS_STATUS_SENSOR_3D_MAG
            | m.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | m.MAV_SYS_STATUS_SENSOR_GPS
            | m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | m.MAV_SYS_STATUS_AHRS | m.MAV_SYS_STATUS_PREARM_CHECK)


@dataclass(frozen=True)
class Warmup:
    """State of the sensors ``t`` simulated seconds after boot, for a warm-up of ``total_s``."""

    total_s: float
    t: float

    @property
    def done(self) -> bool:
        return self.t >= self.total_s

    @property
    def frac(self) -> float:
        return 1.0 if self.total_s <= 0 else min(1.0, max(0.0, self.t / self.total_s))

    @property
    def gps_fix(self) -> bool:
        return self.frac >= GPS_AT

    def gps_raw_int(self, now_us: int, lat_e7: int, lon_e7: int, alt_mm: int):
        f = self.frac
        fix = m.GPS_FIX_TYPE_3D_FIX if self.gps_fix else m.GPS_FIX_TYPE_NO_FIX
        sats = 0 if not self.gps_fix else min(10, 6 + int(4 * f))
        hdop = 9999 if not self.gps_fix else int(250 - 130 * f)       # cm: 2.5 -> 1.2
        lat, lon = (lat_e7, lon_e7) if self.gps_fix else (0, 0)
        return m.MAVLink_gps_raw_int_message(now_us, fix, lat, lon, alt_mm if self.gps_fix else 0,
                                             hdop, hdop, 0, 65535, sats)

    def ekf_flags(self) -> int:
        if self.done:
            return _EKF_GOOD
        if self.frac < GPS_AT / 2:
            return m.EKF_UNINITIALIZED
        return m.EKF_ATTITUDE | m.EKF_VELOCITY_VERT | m.EKF_POS_VERT_ABS | m.EKF_CONST_POS_MODE

    def ekf_status_report(self):
        var = 0.05 if self.done else 1.0 - 0.8 * self.frac
        return m.MAVLink_ekf_status_report_message(self.ekf_flags(), var, var, var, var, 0.0)

    def sys_status(self, load: int = 200):
        health = _SENSORS & ~(m.MAV_SYS_STATUS_SENSOR_GPS | m.MAV_SYS_STATUS_AHRS | m.MAV_SYS_STATUS_PREARM_CHECK)
        if self.gps_fix:
            health |= m.MAV_SYS_STATUS_SENSOR_GPS
        if self.done:
            health |= m.MAV_SYS_STATUS_AHRS | m.MAV_SYS_STATUS_PREARM_CHECK
        return m.MAVLink_sys_status_message(_SENSORS, _SENSORS, health, load, 12600, -1, -1, 0, 0, 0, 0, 0, 0)

    def prearm_failure(self) -> str | None:
        """The first failing pre-arm check (without its "PreArm: " prefix), or None."""
        return None if self.done else NEED_POSITION
