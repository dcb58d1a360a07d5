"""Pictures of the occupant: headless frames of a run, its animation and a key-frame strip.

The plant's pybullet world has collision shapes only where contact happens (seat, feet, back), so it
cannot be photographed as it is. A `Renderer` therefore owns a second, visual-only pybullet world
(DIRECT mode, software renderer: no display, no GPU) with one shape per body part, the seat, the
foot plates, the wheel and the belt, and poses it from a `SceneState` copied from the plant at a
communication point. Capturing a state costs a few microseconds; rendering happens after the run, so
a run that asks for no pictures pays nothing and one that does pays only for its frames.

Views (sled frame, x forward, y left, z up): `side` looks from the occupant's right (orthographic, as
a high-speed camera beside a sled does, so excursions read true to scale) and `three_quarter` from
front-right and above (perspective).
"""
from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from modelDescription.tables import default_tables

STANDARD_GRAVITY = 9.80665  # m/s^2, for the stamp in G

# Drawn radii of the body parts (m). Illustration only: the physics uses modelDescription/body.py.
# Assumed, roughly the AM50 limb girths of the Hybrid III 50th male.
PART_RADIUS = {"pelvis": 0.11, "thorax": 0.13, "scapula": 0.03, "upper_arm": 0.045, "forearm": 0.038,
               "hand": 0.03, "thigh": 0.075, "leg": 0.055, "foot": 0.035}
HEAD_RADIUS = 0.095             # m, sphere about the head CG
HAND_LENGTH = 0.09              # m, wrist to knuckles (de Leva 1996: 0.0862 m)
FOOT_LENGTH = 0.24              # m, drawn heel to toe (de Leva 1996: 0.2581 m)

SKIN = (0.93, 0.76, 0.62, 1.0)
SEAT = (0.45, 0.47, 0.52, 1.0)
PLATE = (0.25, 0.55, 0.85, 1.0)
WHEEL = (0.15, 0.15, 0.15, 1.0)
BELT = (0.85, 0.35, 0.1, 1.0)
TRAIL_RGB = (200, 0, 0)


@dataclass(frozen=True)
class SceneState:
    """What one picture needs, copied from the plant at one communication point (sled frame, m)."""

    time: float                       # s
    acceleration: float               # m/s^2, sled deceleration
    nodes: np.ndarray                 # (17, 3, 3) body-part nodes (bodies.csv order)
    head_cg: np.ndarray               # (3,)
    environment: tuple                # ((position, quaternion), ...) of the environment shapes
    belt: tuple                       # polylines (k, 3) of the webbings


@dataclass(frozen=True)
class View:
    name: str
    eye: tuple[float, float, float]      # camera position relative to the target
    fov_deg: float                       # vertical field of view


# The side view is a telephoto from 8 m (near-orthographic: scale within ±3 % across the occupant's
# width), so excursions read true to scale against its 100 mm bar, as on a sled's high-speed camera.
VIEWS = (View("side", (0.0, -8.0, 0.0), 10.6), View("three_quarter", (2.1, -1.9, 1.1), 40.0))
TARGET = np.array([0.28, 0.0, 0.25])     # m: the middle of the occupant and the rig


def capture(occupant, t: float) -> SceneState:  # noqa: ANN001 - plant.Occupant
    """The occupant's and the rig's state now (the plant's public read-outs only)."""
    scene = occupant.scene()
    acceleration = occupant.pulse.acceleration(t)
    return SceneState(time=t, acceleration=acceleration, nodes=occupant.nodes().copy(),
                      head_cg=occupant.head_cg().copy(), environment=tuple(scene["poses"]),
                      belt=tuple(np.asarray(p, dtype=float) for p in scene["belt"]))


class FrameSchedule:
    """When to capture: every `interval` s of simulated time from `start`, plus given key times."""

    def __init__(self, start: float, end: float, interval: float | None, key_times: Sequence[float] = ()) -> None:
        times = list(np.arange(start, end + 1e-9, interval)) if interval else []
        self.times = np.array(sorted(set(np.round(times + list(key_times), 9))))
        self.next = 0

    def due(self, t: float, h: float) -> bool:
        """True when the communication point t is the nearest one to the next scheduled time."""
        if self.next >= len(self.times) or t + 0.5 * h <= self.times[self.next]:
            return False
        while self.next < len(self.times) and t + 0.5 * h > self.times[self.next]:
            self.next += 1
        return True


ANIMATION_FILE = "animation.mp4"
KEY_FRAMES_FILE = "key_frames.png"


class RunPictures:
    """The scene states one run captures (on its schedule) and the picture files made from them.

    Holds plain arrays only, so a run's pictures travel back from a worker process with its result."""

    def __init__(self, occupant, t_start: float, t_end: float, interval: float | None,  # noqa: ANN001
                 fps: float, key_times: Sequence[float], pulse_start: float) -> None:
        self.schedule = FrameSchedule(t_start, t_end, interval, key_times)
        self.animate, self.fps, self.key_times = interval is not None, fps, tuple(key_times)
        self.pulse_start = pulse_start
        self.scene = occupant.scene()
        self.states: list[SceneState] = []

    def offer(self, t: float, h: float, occupant) -> None:  # noqa: ANN001
        """Capture the state at communication point t if the schedule wants it (cheap otherwise)."""
        if self.schedule.due(t, h):
            self.states.append(capture(occupant, t))

    def write(self, folder: Path) -> list[Path]:
        """animation.mp4 (when asked) and key_frames.png (when key times were given)."""
        files = []
        if not self.states:
            return files
        if self.animate:
            frames = render_frames(self.states, self.scene, self.pulse_start)
            files.append(write_animation(folder / ANIMATION_FILE, frames, self.fps))
        if self.key_times:
            strip = key_frame_strip(self.states, self.scene, self.key_times, t_trail_start=self.pulse_start)
            files.append(write_png(folder / KEY_FRAMES_FILE, strip))
        return files


class Renderer:
    """A visual-only pybullet world posed from SceneStates; `frame()` returns an RGB array."""

    def __init__(self, scene: dict, first: SceneState, width: int = 480, height: int = 352) -> None:
        import pybullet as pb
        self.pb, self.width, self.height = pb, width, height
        self.cid = pb.connect(pb.DIRECT)
        tables = default_tables()
        self.body_names = list(tables.bodies)
        self.joint_children = self._children(tables)
        # body parts are rigid, so each capsule gets its length once, from the first state
        self._parts = [self._part(name, a, b) for name, (a, b) in zip(self.body_names, self._ends(first))]
        self._head = self._sphere(HEAD_RADIUS, SKIN)
        self._environment = [self._shape(dims, PLATE if kind == "plate" else SEAT) for kind, dims in scene["shapes"]]
        self._wheel = self._ring(*(np.asarray(v, dtype=float) for v in scene["wheel"]))
        self._cameras = {v.name: self._camera(v) for v in VIEWS}

    # ------------------------------------------------------------------ building the visual world
    @staticmethod
    def _children(tables) -> dict[str, str]:  # noqa: ANN001
        """The distal body of each body part whose drawn segment ends at a joint (proximal -> distal)."""
        joints = tables.joints.drop_duplicates("joint")
        # the trunk is drawn up its middle; the shoulder girdle as the clavicle, out to the shoulder
        prefer = {"pelvis": "thorax", "thorax": "head"}
        children: dict[str, str] = {f"scapula_{s}": f"upper_arm_{s}" for s in "rl"}
        for prox, dist in zip(joints["proximal"], joints["distal"]):
            if prox in prefer:
                children[prox] = prefer[prox]
            else:
                children.setdefault(prox, dist)
        return children

    def _body(self, shape: int) -> int:
        return self.pb.createMultiBody(baseMass=0, baseVisualShapeIndex=shape, baseCollisionShapeIndex=-1,
                                       physicsClientId=self.cid)

    def _sphere(self, radius: float, rgba) -> int:  # noqa: ANN001
        return self._body(self.pb.createVisualShape(self.pb.GEOM_SPHERE, radius=radius, rgbaColor=rgba,
                                                    physicsClientId=self.cid))

    def _capsule(self, radius: float, length: float, rgba) -> int:  # noqa: ANN001
        """A capsule along its local z, centred at its base position."""
        return self._body(self.pb.createVisualShape(self.pb.GEOM_CAPSULE, radius=radius, length=length,
                                                    rgbaColor=rgba, physicsClientId=self.cid))

    def _part(self, name: str, a: np.ndarray, b: np.ndarray) -> int:
        kind = _kind(name)
        if kind == "head":
            return -1
        radius = PART_RADIUS[kind]
        return self._capsule(radius, max(float(np.linalg.norm(b - a)) - 2 * radius, 1e-3), SKIN)

    def _shape(self, dims, rgba) -> int:  # noqa: ANN001
        half = [float(x) for x in dims]
        return self._body(self.pb.createVisualShape(self.pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                                                    physicsClientId=self.cid))

    def _ring(self, centre: np.ndarray, normal: np.ndarray, radius: float) -> list[int]:
        """The steering wheel rim as 16 short capsules on a circle."""
        normal = normal / np.linalg.norm(normal)
        e1 = np.cross(normal, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(normal, e1)
        n = 16
        angles = np.linspace(0, 2 * np.pi, n + 1)
        pts = centre + radius * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
        ids = []
        for a, b in zip(pts[:-1], pts[1:]):
            ids.append(self._capsule(0.014, float(np.linalg.norm(b - a)), WHEEL))
            self._place(ids[-1], a, b)
        return ids

    # ------------------------------------------------------------------ posing
    def _place(self, body: int, a: np.ndarray, b: np.ndarray) -> None:
        """Put a capsule (along its local z) midway between points a and b, aligned with b - a."""
        d = b - a
        L = float(np.linalg.norm(d))
        z = d / L if L > 1e-9 else np.array([0.0, 0.0, 1.0])
        axis = np.cross([0.0, 0.0, 1.0], z)
        s, c = float(np.linalg.norm(axis)), float(z[2])
        if s < 1e-9:
            q = [0.0, 0.0, 0.0, 1.0] if c > 0 else [1.0, 0.0, 0.0, 0.0]
        else:
            half = math.atan2(s, c) / 2
            q = [*(axis / s * math.sin(half)), math.cos(half)]
        self.pb.resetBasePositionAndOrientation(body, ((a + b) / 2).tolist(), q, physicsClientId=self.cid)

    def _ends(self, state: SceneState) -> list[tuple[np.ndarray, np.ndarray]]:
        """The drawn segment of each body part: joint centre to the next joint centre (or to the
        knuckles and the toes), from the nodes (node 1 = origin, 2 on X, 3 on Y: docs/design.md)."""
        nodes = state.nodes
        origin = {n: nodes[i, 0] for i, n in enumerate(self.body_names)}
        ends = []
        for i, name in enumerate(self.body_names):
            x = nodes[i, 1] - nodes[i, 0]
            y = nodes[i, 2] - nodes[i, 0]
            x, y = x / np.linalg.norm(x), y / np.linalg.norm(y)
            a = origin[name]
            kind = _kind(name)
            if kind == "hand":
                b = a - HAND_LENGTH * y
            elif kind == "foot":
                a = a - 0.05 * x - 0.06 * y           # heel, from the ankle (modelDescription/body.py's foot geometry)
                b = a + FOOT_LENGTH * x
            elif kind == "head":
                b = a
            else:
                b = origin[self.joint_children[name]]
            ends.append((a, b))
        return ends

    def _pose(self, state: SceneState) -> None:
        pb = self.pb
        for body, (a, b) in zip(self._parts, self._ends(state)):
            if body >= 0:
                self._place(body, a, b)
        pb.resetBasePositionAndOrientation(self._head, state.head_cg.tolist(), [0, 0, 0, 1.0],
                                           physicsClientId=self.cid)
        for body, (pos, orn) in zip(self._environment, state.environment):
            pb.resetBasePositionAndOrientation(body, list(pos), list(orn), physicsClientId=self.cid)

    # ------------------------------------------------------------------ cameras and pictures
    def _camera(self, view: View) -> tuple[list[float], list[float], np.ndarray]:
        pb = self.pb
        eye = TARGET + np.array(view.eye)
        up = [0.0, 0.0, 1.0]
        V = pb.computeViewMatrix(eye.tolist(), TARGET.tolist(), up, physicsClientId=self.cid)
        aspect = self.width / self.height
        P = list(pb.computeProjectionMatrixFOV(view.fov_deg, aspect, 0.5, 20.0, physicsClientId=self.cid))
        # pybullet matrices are column-major; the product maps world points to clip space
        M = np.array(P).reshape(4, 4).T @ np.array(V).reshape(4, 4).T
        return list(V), P, M

    def project(self, view: str, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates (column, row) of world points (n, 3) in a view's picture."""
        M = self._cameras[view][2]
        p = np.c_[np.asarray(points, dtype=float).reshape(-1, 3), np.ones(len(np.asarray(points).reshape(-1, 3)))]
        clip = p @ M.T
        ndc = clip[:, :3] / clip[:, 3:4]
        return np.c_[(ndc[:, 0] + 1) / 2 * self.width, (1 - ndc[:, 1]) / 2 * self.height]

    def picture(self, state: SceneState, view: str) -> np.ndarray:
        """An RGB picture (height, width, 3) of one view of the state."""
        pb = self.pb
        self._pose(state)
        V, P, _ = self._cameras[view]
        img = pb.getCameraImage(self.width, self.height, V, P, renderer=pb.ER_TINY_RENDERER,
                                lightDirection=[1.0, -1.5, 2.0], shadow=0,
                                flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=self.cid)
        return np.reshape(np.asarray(img[2], dtype=np.uint8), (self.height, self.width, 4))[:, :, :3].copy()

    def close(self) -> None:
        if self.cid is not None:
            self.pb.disconnect(physicsClientId=self.cid)
            self.cid = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc) -> None:  # noqa: ANN002
        self.close()


def _kind(body_name: str) -> str:
    return body_name.removesuffix("_r").removesuffix("_l")


@functools.lru_cache(maxsize=8)
def _font(size: int):  # noqa: ANN202 - PIL font
    from PIL import ImageFont
    return ImageFont.load_default(size=size)


def annotate(picture: np.ndarray, renderer: Renderer, view: str, state: SceneState, trail: np.ndarray,
             label: str) -> np.ndarray:
    """Draw the belt webbing, the head CG trail, the view's label and the time/pulse stamp."""
    from PIL import Image, ImageDraw
    img = Image.fromarray(picture)
    draw = ImageDraw.Draw(img)
    belt_rgb = tuple(int(255 * c) for c in BELT[:3])
    for line in state.belt:
        if len(line) > 1:
            draw.line([tuple(p) for p in renderer.project(view, line)], fill=belt_rgb, width=4, joint="curve")
    if len(trail) > 1:
        draw.line([tuple(p) for p in renderer.project(view, trail)], fill=TRAIL_RGB, width=2)
    if len(trail):
        x, y = renderer.project(view, trail[-1:])[0]
        draw.ellipse([x - 3, y - 3, x + 3, y + 3], fill=TRAIL_RGB)
    if label:
        draw.text((8, 6), label, fill=(40, 40, 40), font=_font(14))
    draw.text((8, img.height - 22), stamp_text(state), fill=(0, 0, 0), font=_font(15))
    if view == "side":   # near-orthographic: one scale in the occupant's mid-plane
        a, b = renderer.project(view, np.array([TARGET, TARGET + [0.1, 0.0, 0.0]]))
        px = float(b[0] - a[0])
        x0, y0 = img.width - max(px, 50) - 14, img.height - 14
        draw.line([(x0, y0), (x0 + px, y0)], fill=(0, 0, 0), width=3)
        draw.text((x0, y0 - 18), "100 mm", fill=(0, 0, 0), font=_font(12))
    return np.asarray(img)


def stamp_text(state: SceneState) -> str:
    return f"t = {state.time * 1000:6.1f} ms   sled {state.acceleration / STANDARD_GRAVITY:4.2f} G"


def _trail(states: Sequence[SceneState], upto: int, t_trail_start: float) -> np.ndarray:
    """Head CG positions from t_trail_start up to state `upto`."""
    return np.array([s.head_cg for s in states[: upto + 1] if s.time >= t_trail_start - 1e-9]).reshape(-1, 3)


def render_frames(states: Sequence[SceneState], scene: dict, t_trail_start: float = 0.0,
                  views: Sequence[str] = ("side", "three_quarter"), width: int = 480,
                  height: int = 352) -> list[np.ndarray]:
    """One picture per state, the views side by side, each with the head CG trail from t_trail_start."""
    frames = []
    with Renderer(scene, states[0], width, height) as r:
        for i, state in enumerate(states):
            trail = _trail(states, i, t_trail_start)
            panels = [annotate(r.picture(state, v), r, v, state, trail, v.replace("_", "-") + " view")
                      for v in views]
            frames.append(np.concatenate(panels, axis=1))
    return frames


def write_animation(path: Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Encode frames as H.264 MP4 (yuv420p, playable everywhere) with the ffmpeg that the
    imageio-ffmpeg wheel ships; written under a temporary name, then renamed."""
    import imageio_ffmpeg

    from cosim.shared.files import write_atomic
    height, width = frames[0].shape[:2]

    def encode(tmp: Path) -> None:
        writer = imageio_ffmpeg.write_frames(str(tmp), (width, height), fps=fps, codec="libx264",
                                             pix_fmt_out="yuv420p", quality=7, macro_block_size=16,
                                             output_params=["-f", "mp4", "-movflags", "+faststart"],
                                             ffmpeg_log_level="error")
        writer.send(None)   # start the encoder
        try:
            for f in frames:
                writer.send(np.ascontiguousarray(f))
        finally:
            writer.close()
    return write_atomic(path, encode)


def read_animation(path: Path) -> tuple[dict, list[np.ndarray]]:
    """The metadata (size, fps, ...) and frames of an animation written by `write_animation`."""
    import imageio_ffmpeg
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(h, w, 3) for f in reader]
    return meta, frames


def key_frame_strip(states: Sequence[SceneState], scene: dict, times: Sequence[float], view: str = "side",
                    t_trail_start: float = 0.0) -> np.ndarray:
    """The pictures nearest to `times`, left to right, each stamped with its time (one RGB array)."""
    all_times = np.array([s.time for s in states])
    picked = [int(np.argmin(np.abs(all_times - t))) for t in times]
    with Renderer(scene, states[0], 360, 352) as r:
        panels = [annotate(r.picture(states[i], view), r, view, states[i], _trail(states, i, t_trail_start), "")
                  for i in picked]
    gap = np.full((panels[0].shape[0], 4, 3), 255, dtype=np.uint8)
    out = [panels[0]]
    for p in panels[1:]:
        out += [gap, p]
    return np.concatenate(out, axis=1)


def write_png(path: Path, picture: np.ndarray) -> Path:
    from PIL import Image

    from cosim.shared.files import write_atomic
    return write_atomic(path, lambda tmp: Image.fromarray(picture).save(tmp, format="PNG", optimize=True))
