"""The robot description (one MJCF file) and the camera's kinematic chain through pytorch-kinematics."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import torch

ROBOT_XML = Path(__file__).with_name("assets") / "locobot.xml"
JOINTS = ("base_x", "base_y", "base_yaw", "pan", "tilt")     # the chain's joint order
CAMERA_FRAME = "camera_optical"                              # OpenCV optical frame: x right, y down, z forward
CAMERA_NAME = "rgbd"


def _base_radius(path: Path = ROBOT_XML) -> float:
    """The radius [m] of the base's cylinder (geom ``robot_base``) in the robot description."""
    import xml.etree.ElementTree as ET

    geom = ET.parse(path).getroot().find(".//geom[@name='robot_base']")
    return float(geom.get("size").split()[0])


ROBOT_RADIUS = _base_radius()                                # [m], the base's footprint (the MJCF's robot_base)


@dataclass(frozen=True)
class CameraSpec:
    """Pinhole intrinsics ``fx, fy, cx, cy`` [px] (OpenCV: pixel centres at integer coordinates) and the
    image size; ``near``/``far`` clip depth [m]."""

    width: int
    height: int
    fx: float
    fy: float
    near: float = 0.05
    far: float = 20.0

    @property
    def cx(self) -> float:
        return self.width / 2 - 0.5

    @property
    def cy(self) -> float:
        return self.height / 2 - 0.5

    def matrix(self) -> torch.Tensor:
        """The ``(3, 3)`` intrinsics matrix."""
        return torch.tensor([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @staticmethod
    def from_fov(width: int, height: int, hfov_deg: float, vfov_deg: float | None = None) -> "CameraSpec":
        """From horizontal (and vertical) field of view; without ``vfov`` the pixels are square."""
        import math

        fx = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
        fy = fx if vfov_deg is None else (height / 2) / math.tan(math.radians(vfov_deg) / 2)
        return CameraSpec(width, height, fx, fy)


CAMERAS = {
    "default": CameraSpec.from_fov(320, 240, 69.0),              # square pixels, ≈ 69° × 54°
    "d435": CameraSpec.from_fov(640, 480, 69.0, 42.0),           # RealSense D435 colour stream, 69° × 42°
}


def camera_spec(name_or_spec: str | CameraSpec) -> CameraSpec:
    if isinstance(name_or_spec, CameraSpec):
        return name_or_spec
    try:
        return CAMERAS[name_or_spec]
    except KeyError:
        raise ValueError(f"unknown camera preset {name_or_spec!r}; choose from {sorted(CAMERAS)}") from None


def _patch_pytorch_kinematics_joint_types() -> None:
    """pytorch-kinematics 0.10 looks joint types up by MuJoCo enum; MuJoCo ≥ 3.3 hands it numpy ints, which
    no longer compare equal to the enums. Key its table by plain ints (idempotent)."""
    from pytorch_kinematics import mjcf

    mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in mjcf.JOINT_TYPE_MAP.items()}


@lru_cache(maxsize=4)
def camera_chain(xml_path: str = str(ROBOT_XML)):
    """The serial chain world → ``camera_optical`` with joints :data:`JOINTS`."""
    import pytorch_kinematics as pk

    _patch_pytorch_kinematics_joint_types()
    chain = pk.build_serial_chain_from_mjcf(Path(xml_path).read_text(), CAMERA_FRAME)
    names = tuple(chain.get_joint_parameter_names())
    if names != JOINTS:
        raise ValueError(f"{xml_path}: expected camera chain joints {JOINTS}, found {names}")
    return chain


def world_from_camera(pose: torch.Tensor, pan: torch.Tensor | float, tilt: torch.Tensor | float,
                      xml_path: str = str(ROBOT_XML)) -> torch.Tensor:
    """Camera pose ``(..., 4, 4)`` (OpenCV optical frame in world) for base poses ``(..., 3)`` = (x, y, θ)
    and pan/tilt angles [rad], by forward kinematics of the robot description."""
    pose = torch.as_tensor(pose, dtype=torch.float64)
    batch = pose.shape[:-1]
    pan = torch.as_tensor(pan, dtype=torch.float64).expand(batch)
    tilt = torch.as_tensor(tilt, dtype=torch.float64).expand(batch)
    q = torch.cat([pose, pan[..., None], tilt[..., None]], -1).reshape(-1, len(JOINTS))
    chain = camera_chain(xml_path).to(dtype=torch.float64)
    return chain.forward_kinematics(q).get_matrix().reshape(*batch, 4, 4)
