"""Where fluid enters and leaves, and how solids move: the host side, in float64.

* :func:`emitter_sites`: the lattice sites of an ``[[emitter]]`` (world coordinates, spacing
  ``s`` apart): a rectangle or disc face perpendicular to its velocity, or a box below its level.
* :class:`EmitterSchedule`: when a face emits its layers. A face moving fluid at speed
  ``|v|`` through its ``S`` sites carries the full flow ``m S |v| / s`` (≈ ρ0 |v| S s²); layers
  are emitted every ``Δt = max(s/|v|, S m / rate)`` from ``start`` on (``m`` the fluid particle's
  mass, ≈ ρ0 s³), layer ``k`` due at
  ``start + k Δt`` and placed ``v (t - t_k)`` downstream of the face, so that layers emitted at
  full flow lie exactly one spacing apart, whatever the time step.
* :func:`rigid_transform`: a prescribed motion at time t as ``x(t) = R(t) x0 + b(t)`` with the
  velocity field ``v(x) = v_c + ω × (x - c(t))`` (Rodrigues' rotation formula; keyframes linear in
  translation and spherical-linear in rotation, Shoemake 1985).
* :func:`spare_slots`: the inactive slots a scene needs when ``[simulation].capacity`` is 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "EmitterSchedule",
    "RigidPose",
    "emitter_frame",
    "emitter_site_estimate",
    "emitter_sites",
    "euler_matrix",
    "rigid_transform",
    "spare_slots",
]


def emitter_frame(velocity) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, u, w): the face normal n = v/|v| and two unit axes spanning the face,
    u = normalize(Y × n) (X × n where n is along Y), w = n × u."""
    n = np.asarray(velocity, np.float64)
    n = n / np.linalg.norm(n)
    ref = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.999 else np.array([1.0, 0.0, 0.0])
    u = np.cross(ref, n)
    u /= np.linalg.norm(u)
    return n, u, np.cross(n, u)


def _centred(length: float, s: float) -> np.ndarray:
    """Offsets of ``floor(length/s)`` sites (at least one) spaced ``s``, centred on 0."""
    count = max(1, int(math.floor(length / s + 1e-6)))
    return (np.arange(count) - 0.5 * (count - 1)) * s


def emitter_site_estimate(emitter, spacing: float) -> float:
    """About how many sites :func:`emitter_sites` makes (before making them: a face or box
    whose lattice would not fit in memory is refused first)."""
    s = float(spacing)
    if emitter.shape == "box":
        top = emitter.upper[1] if emitter.level is None else min(emitter.upper[1], emitter.level)
        extent = [
            emitter.upper[0] - emitter.lower[0],
            top - emitter.lower[1],
            emitter.upper[2] - emitter.lower[2],
        ]
        return math.prod(max(e / s, 0.0) + 1.0 for e in extent)
    if emitter.shape == "rectangle":
        return (emitter.size[0] / s + 1.0) * (emitter.size[1] / s + 1.0)
    return (2.0 * emitter.radius / s + 1.0) ** 2


def emitter_sites(emitter, spacing: float) -> np.ndarray:
    """The lattice sites of ``emitter`` (an EmitterConfig), (S, 3) float64 world coordinates."""
    s = float(spacing)
    if emitter.shape == "box":
        lower, upper = np.asarray(emitter.lower, np.float64), np.asarray(emitter.upper, np.float64)
        top = upper[1] if emitter.level is None else min(upper[1], float(emitter.level))
        axes = []
        for a in range(3):
            hi = top if a == 1 else upper[a]
            count = int(math.floor((hi - lower[a]) / s + 1e-6))
            axes.append(lower[a] + (np.arange(max(count, 0)) + 0.5) * s)
        grid = np.meshgrid(*axes, indexing="ij")
        return np.stack([g.ravel() for g in grid], axis=1)
    _, u, w = emitter_frame(emitter.velocity)
    if emitter.shape == "rectangle":
        a, b = np.meshgrid(_centred(emitter.size[0], s), _centred(emitter.size[1], s), indexing="ij")
        a, b = a.ravel(), b.ravel()
    else:
        r = float(emitter.radius)
        span = (np.arange(-math.floor(r / s + 1e-6), math.floor(r / s + 1e-6) + 1)) * s
        a, b = np.meshgrid(span, span, indexing="ij")
        inside = a * a + b * b <= r * r * (1 + 1e-9)
        a, b = a[inside], b[inside]
    centre = np.asarray(emitter.center, np.float64)
    return centre + a[:, None] * u + b[:, None] * w


@dataclass(frozen=True)
class EmitterSchedule:
    """When one emitter emits (see the module notes): a face every ``interval`` seconds from
    ``start`` to ``end``; a box (``interval`` = 0) at every step in that window."""

    start: float
    end: float
    interval: float
    velocity: np.ndarray
    sites: int

    @classmethod
    def of(cls, emitter, spacing: float, particle_mass: float) -> EmitterSchedule:
        """The schedule of ``emitter`` on the lattice of ``spacing``, each particle of
        ``particle_mass`` [kg] (the fluid's, ~ρ0 s³: model.assembly.fluid_particle_mass)."""
        sites = len(emitter_sites(emitter, spacing))
        v = np.asarray(emitter.velocity, np.float64)
        end = math.inf if emitter.end is None else float(emitter.end)
        interval = 0.0
        if emitter.shape != "box":
            interval = spacing / float(np.linalg.norm(v))
            if emitter.rate > 0.0:
                interval = max(interval, sites * particle_mass / emitter.rate)
        return cls(float(emitter.start), end, interval, v, sites)

    def layers_due(self, time: float) -> int:
        """Layers a face has emitted by ``time`` (those due at or before it, none after end)."""
        if time < self.start:
            return 0
        last = min(time, self.end)
        count = int(math.floor((last - self.start) / self.interval + 1e-9)) + 1
        if self.end < math.inf and self.start + (count - 1) * self.interval >= self.end:
            count -= 1  # a layer due exactly at end is not emitted
        return max(count, 0)

    def active(self, time: float) -> bool:
        return self.start <= time < self.end

    def particles_by(self, time: float, dt: float) -> float:
        """Most particles emitted by ``time`` (a box: one fill per step, bounded by its sites)."""
        if self.interval > 0.0:
            return float(self.layers_due(time) * self.sites)
        return float(self.sites) * (1.0 + (0.0 if time < self.start else 0.0))


def spare_slots(config, scene_particles: int) -> int:
    """Inactive slots to allocate: ``[simulation].capacity`` − the scene's particles when set,
    else the layers every face can emit over ``frames`` plus each box's sites (a box refills at
    most its own volume at a time; a sink hands slots back)."""
    cap = config.simulation.capacity
    if cap:
        return max(0, cap - scene_particles)
    if not config.emitter:
        return 0
    from .assembly import fluid_particle_mass

    duration = config.simulation.frames / config.simulation.fps
    total = 0.0
    fluid = config.fluid
    mass = fluid_particle_mass(fluid)
    for e in config.emitter:
        sched = EmitterSchedule.of(e, fluid.spacing, mass)
        total += sched.particles_by(duration, 0.0)
    return int(math.ceil(total))


# --------------------------------------------------------------------------------------------
# Rigid motion
# --------------------------------------------------------------------------------------------


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues: R = I + sin θ K + (1 - cos θ) K², K the cross-product matrix of the unit axis."""
    k = np.asarray(axis, np.float64)
    k = k / np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * kx + (1.0 - math.cos(angle)) * (kx @ kx)


def euler_matrix(degrees) -> np.ndarray:
    """Euler XYZ (degrees): R = Rz Ry Rx, as meshes are placed (rotation about X first)."""
    ax, ay, az = (math.radians(float(d)) for d in degrees)
    rx = axis_angle_matrix((1, 0, 0), ax)
    ry = axis_angle_matrix((0, 1, 0), ay)
    rz = axis_angle_matrix((0, 0, 1), az)
    return rz @ ry @ rx


def _log_rotation(r: np.ndarray) -> np.ndarray:
    """The rotation vector θ k of R (axis times angle, θ in [0, π])."""
    cos = np.clip(0.5 * (np.trace(r) - 1.0), -1.0, 1.0)
    angle = math.acos(cos)
    if angle < 1e-12:
        return np.zeros(3)
    if math.pi - angle < 1e-6:  # near π: the axis from the symmetric part
        m = 0.5 * (r + np.eye(3))
        k = m[np.argmax(np.diag(m))]
        return angle * k / np.linalg.norm(k)
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return angle * v / (2.0 * math.sin(angle))


@dataclass(frozen=True)
class RigidPose:
    """A solid's pose at one time: x = ``rotation`` x0 + ``offset`` for its rest samples x0;
    v(x) = ``velocity`` + ``omega`` × (x − ``pivot``) (pivot: where the rest pivot is now)."""

    rotation: np.ndarray
    offset: np.ndarray
    velocity: np.ndarray
    omega: np.ndarray
    pivot: np.ndarray

    def matrix(self) -> np.ndarray:
        """The 4×4 transform (column vectors: x' = M [x, 1])."""
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = self.rotation, self.offset
        return m


def rigid_transform(motion, pivot, time: float) -> RigidPose:
    """The pose of ``motion`` (a MotionConfig) at ``time`` about the rest pivot ``pivot``."""
    c = np.asarray(motion.center if motion.center is not None else pivot, np.float64)
    zero = np.zeros(3)
    if motion.type == "translate":
        v = np.asarray(motion.velocity, np.float64)
        d = v * time
        return RigidPose(np.eye(3), d, v, zero, c + d)
    if motion.type == "rotate":
        axis = np.asarray(motion.axis, np.float64)
        axis = axis / np.linalg.norm(axis)
        r = axis_angle_matrix(axis, motion.angular_velocity * time)
        return RigidPose(r, c - r @ c, zero, motion.angular_velocity * axis, c)
    if motion.type == "keyframes":
        frames = motion.keyframes
        times = [k.time for k in frames]
        j = int(np.searchsorted(times, time, side="right"))
        if j == 0 or j == len(frames):  # before the first, after the last: held
            k = frames[0] if j == 0 else frames[-1]
            r, d = euler_matrix(k.rotation), np.asarray(k.translation, np.float64)
            return RigidPose(r, c + d - r @ c, zero, zero, c + d)
        k0, k1 = frames[j - 1], frames[j]
        span = k1.time - k0.time
        f = (time - k0.time) / span
        d0, d1 = np.asarray(k0.translation, np.float64), np.asarray(k1.translation, np.float64)
        r0, r1 = euler_matrix(k0.rotation), euler_matrix(k1.rotation)
        delta = _log_rotation(r1 @ r0.T)  # world-frame rotation vector from pose 0 to pose 1
        angle = float(np.linalg.norm(delta))
        step = axis_angle_matrix(delta, f * angle) if angle > 0.0 else np.eye(3)
        r = step @ r0
        d = d0 + f * (d1 - d0)
        return RigidPose(r, c + d - r @ c, (d1 - d0) / span, delta / span, c + d)
    return RigidPose(np.eye(3), zero, zero, zero, c)
