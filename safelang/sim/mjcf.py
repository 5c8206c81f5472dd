"""Scene + robot description → one MuJoCo model (MJCF text)."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from safelang.sim.robot import CAMERA_NAME, ROBOT_XML, CameraSpec
from safelang.sim.scenes import Box, Scene

PIXEL_PITCH = 1e-5          # [m]; only the ratio focal/pitch matters to MuJoCo


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _add_box(body: ET.Element, assets: ET.Element, box: Box, lift: float = 0.0) -> None:
    attrs = {"name": box.name, "type": "box", "pos": _fmt(box.center[0], box.center[1], box.height / 2 + lift),
             "size": _fmt(box.size[0] / 2, box.size[1] / 2, box.height / 2), "euler": _fmt(0, 0, box.yaw),
             "contype": "0", "conaffinity": "0"}
    if box.pattern:
        r, g, b, a = box.rgba
        dark = (0.35 * r, 0.35 * g, 0.35 * b) if box.pattern == "checker" else (0.05, 0.05, 0.05)
        repeat = (8, 8) if box.pattern == "checker" else (max(1, round(box.size[0] / 0.15)), max(1, round(box.size[1] / 0.15)))
        ET.SubElement(assets, "texture", name=f"tex_{box.name}", type="2d", builtin="checker",
                      rgb1=_fmt(r, g, b), rgb2=_fmt(*dark), width="64", height="64")
        ET.SubElement(assets, "material", name=f"mat_{box.name}", texture=f"tex_{box.name}",
                      texrepeat=_fmt(*repeat), rgba=_fmt(1, 1, 1, a))
        attrs["material"] = f"mat_{box.name}"
    else:
        attrs["rgba"] = _fmt(*box.rgba)
    ET.SubElement(body, "geom", attrs)


def scene_mjcf(scene: Scene, camera: CameraSpec, robot_xml: Path = ROBOT_XML) -> str:
    """The MJCF of ``scene`` with the robot of ``robot_xml``; the robot camera gets ``camera``'s intrinsics.

    Geoms are named after the scene objects (plus ``floor``), so segmentation maps back to them. Low
    semantic objects sit on the floor; thin ones (tape on a taped-off area) are lifted above what they lie on.
    """
    root = ET.parse(robot_xml).getroot()
    root.set("model", f"safelang_{scene.name}")
    visual = ET.SubElement(root, "visual")
    ET.SubElement(visual, "global", offwidth=str(max(camera.width, 640)), offheight=str(max(camera.height, 480)))
    ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.4 0.4 0.4", specular="0 0 0")
    ET.SubElement(visual, "map", znear=str(camera.near / 10), zfar=str(camera.far))
    assets = ET.SubElement(root, "asset")
    ET.SubElement(assets, "texture", name="tex_floor", type="2d", builtin="checker", rgb1="0.78 0.74 0.68",
                  rgb2="0.72 0.68 0.62", width="128", height="128")
    ET.SubElement(assets, "material", name="mat_floor", texture="tex_floor", texrepeat=_fmt(scene.size[0], scene.size[1]))
    world = root.find("worldbody")
    lx, ly = scene.size
    ET.SubElement(world, "light", name="sun", directional="true", pos=_fmt(lx / 2, ly / 2, 4), dir="0.2 0.3 -1",
                  diffuse="0.6 0.6 0.6", specular="0 0 0", castshadow="false")
    ET.SubElement(world, "geom", name="floor", type="plane", pos=_fmt(lx / 2, ly / 2, 0),
                  size=_fmt(lx / 2 + 1, ly / 2 + 1, 0.1), material="mat_floor", contype="0", conaffinity="0")
    for box in scene.physical:
        _add_box(world, assets, box)
    for box in scene.semantic:
        _add_box(world, assets, box, lift=0.0005)
    for box in scene.visual:
        below = max((s.height for s in scene.semantic if s.contains([box.center])[0]), default=0.0)
        _add_box(world, assets, box, lift=below + 0.001)
    cam = root.find(f".//camera[@name='{CAMERA_NAME}']")
    if cam is None:
        raise ValueError(f"{robot_xml} has no camera named {CAMERA_NAME!r}")
    cam.attrib.pop("fovy", None)
    cam.set("resolution", f"{camera.width} {camera.height}")
    cam.set("sensorsize", _fmt(camera.width * PIXEL_PITCH, camera.height * PIXEL_PITCH))
    cam.set("focalpixel", _fmt(camera.fx, camera.fy))
    return ET.tostring(root, encoding="unicode")
