"""The daemon config's ``world:`` section: the simulated robot's body in a world file.

``camera.source: world`` renders from it; the world attaches to the firmware backend the link
opened (``link.port: emulator`` or ``simavr``). Everything here is what a real robot has and the
world must know: where the camera and sonar sit, the pan-tilt servos, the footprint, wheel slip
and the camera's imperfections.
"""

from __future__ import annotations

from dataclasses import dataclass

from rovi.config.fields import Context, opt
from rovi.config.loader import KeyPath


@dataclass
class CameraMount:
    """Pinhole camera on the robot: position in the robot frame (x forward, y left, z up)."""

    x: float = opt(0.06, lo=-2.0, hi=2.0)
    y: float = opt(0.0, lo=-2.0, hi=2.0)
    z: float = opt(0.12, lo=0.01, hi=5.0, doc="lens height above the floor")
    tilt_deg: float = opt(25.0, lo=-60.0, hi=89.0, doc="down from horizontal")
    yaw_deg: float = opt(0.0, lo=-180.0, hi=180.0, doc="left of the robot's heading")
    hfov_deg: float = opt(62.0, lo=10.0, hi=170.0, doc="horizontal field of view (ignored with calibration)")
    calibration: str | None = opt(None, path="file",
                                  doc="ROS camera_info YAML (rovi calibrate); default: camera.calibration")


@dataclass
class PanTilt:
    """Two servos move the camera: pulse - centre, over us_per_rad, is the angle (pan left, tilt down +)."""

    pan_servo: int = opt(0, lo=0, hi=7)
    tilt_servo: int = opt(1, lo=0, hi=7)
    pan_center_us: int = opt(1500, lo=500, hi=2500)
    tilt_center_us: int = opt(1500, lo=500, hi=2500)
    us_per_rad: float = opt(636.6, lo=-5000.0, hi=5000.0, doc="2000 us per pi rad: a 180-degree servo")
    tilt_us_per_rad: float | None = opt(None, lo=-5000.0, hi=5000.0, doc="default: us_per_rad")

    def validate(self, ctx: Context, path: KeyPath) -> None:
        if self.pan_servo == self.tilt_servo:
            ctx.problem(path + ("tilt_servo",), "must differ from pan_servo")


@dataclass
class SonarMount:
    x: float = opt(0.08, lo=-2.0, hi=2.0)
    y: float = opt(0.0, lo=-2.0, hi=2.0)
    yaw_deg: float = opt(0.0, lo=-180.0, hi=180.0)
    cone_deg: float = opt(15.0, lo=0.0, hi=90.0, doc="full cone angle; the nearest echo in it counts")
    range_mm: int = opt(4500, lo=100, hi=5000, doc="nothing within range reads as this")
    noise_mm: float = opt(0.0, lo=0.0, hi=500.0, doc="std-dev added to each reading")


@dataclass
class ImageEffects:
    noise: float = opt(2.0, lo=0.0, hi=64.0, doc="std-dev of Gaussian sensor noise, grey levels")
    blur: float = opt(0.0, lo=0.0, hi=10.0, doc="Gaussian blur sigma, pixels")
    jpeg_quality: int = opt(0, lo=0, hi=100, doc="0: no JPEG round trip")
    exposure_drift: float = opt(0.0, lo=0.0, hi=0.5, doc="brightness varies by this fraction ...")
    exposure_period_s: float = opt(20.0, lo=0.1, hi=3600.0, doc="... over this period")


@dataclass
class WorldConfig:
    file: str | None = opt(None, path="file", doc="the world file (YAML)")
    start: list[float] = opt(factory=lambda: [0.0, 0.0, 0.0], lo=-360.0, hi=360.0,
                             doc="[x m, y m, heading deg] of the robot at start")
    seed: int = opt(0, lo=0)
    physics_hz: float = opt(100.0, lo=10.0, hi=1000.0, doc="plant steps per second (each reads the backend)")
    footprint_radius_m: float = opt(0.1, lo=0.01, hi=2.0, doc="the robot as a disc, for collisions")
    slip: float = opt(0.0, lo=0.0, hi=0.5, doc="systematic fraction of wheel travel lost to the floor")
    wheel_noise: float = opt(0.0, lo=0.0, hi=0.5, doc="std-dev of per-step random slip, as a fraction")
    wheel_scale: list[float] = opt(factory=list, lo=0.5, hi=1.5,
                                   doc="per wheel, true radius / configured radius (odometry bias)")
    camera: CameraMount = opt(factory=CameraMount)
    pan_tilt: PanTilt | None = None
    sonar: SonarMount = opt(factory=SonarMount)
    image: ImageEffects = opt(factory=ImageEffects)
    log: str | None = opt(None, doc="truth log, JSON lines (default: none unless rovi world run)")

    def validate(self, ctx: Context, path: KeyPath) -> None:
        if len(self.start) != 3:
            ctx.problem(path + ("start",), f"needs [x, y, heading_deg], got {len(self.start)} numbers")
