"""numpy references of the kinematic seed-scene passes ``morph`` and ``wave``.

Same formulas and operation order as ``kernels/kinematic/morph.cl`` and ``kernels/kinematic/wave.cl``
(see their banners for the math); float64 unless the inputs are float32.
Both read a rest position per particle and a time, and return
``(position, normal)``, each (n, 3).
"""
from __future__ import annotations

import numpy as np


def square_grid(nu: int, nv: int, z: float = 0.0) -> np.ndarray:
    """A tessellated square [-1, 1]^2 at height z: (nu * nv, 3) float64 rest positions.

    Cell-centred (no particle on the edges), rows of constant y, x fastest.
    """
    x = (np.arange(nu) + 0.5) / nu * 2.0 - 1.0
    y = (np.arange(nv) + 0.5) / nv * 2.0 - 1.0
    xx, yy = np.meshgrid(x, y, indexing="xy")
    return np.stack([xx.ravel(), yy.ravel(), np.full(nu * nv, z)], axis=1)


def morph_blend(time):
    """blend = |mod(t, 2) - 1| with GLSL mod: 1 flat, 0 sphere."""
    m = time - 2.0 * np.floor(time / 2.0)
    return np.abs(m - 1.0)


def morph(rest: np.ndarray, time: float) -> tuple[np.ndarray, np.ndarray]:
    """Geo-morph between the square (``rest``) and the unit sphere.

    phi = (u - 1) pi = x pi, theta = v pi / 2 = y pi / 2 (u = x + 1, v = y);
    position = rest * blend + s * (1 - blend),
    normal = normalize((0, 0, 1) * blend + s * (1 - blend)), (0, 0, 1) where that is zero.
    """
    rest = np.asarray(rest)
    dt = rest.dtype.type
    pi = dt(np.pi)
    time = dt(time)
    phi = rest[:, 0] * pi
    theta = rest[:, 1] * (pi / dt(2))
    ct = np.cos(theta)
    s = np.stack([ct * np.cos(phi), ct * np.sin(phi), np.sin(theta)], axis=1)
    blend = dt(morph_blend(time))
    rest_w = dt(1) - blend
    position = rest * blend + s * rest_w
    nn = s * rest_w
    nn[:, 2] = blend + nn[:, 2]
    length = np.sqrt(nn[:, 0] * nn[:, 0] + nn[:, 1] * nn[:, 1] + nn[:, 2] * nn[:, 2])
    safe = length > 0
    normal = np.empty_like(nn)
    normal[safe] = nn[safe] / length[safe, None]
    normal[~safe] = (0.0, 0.0, 1.0)
    return position, normal


def wave(rest: np.ndarray, time: float, amplitude: float, wavelength: float, speed: float,
         damping: float, source: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """A circular damped sine wave from ``source`` (x, y) displacing the sheet along +z.

    h = A exp(-damping r) sin(k (r - speed t)) for r < speed t, else 0; k = 2 pi / wavelength;
    normal = normalize(-dh/dx, -dh/dy, 1).
    """
    rest = np.asarray(rest)
    dt = rest.dtype.type
    time, amplitude, wavelength, speed, damping = (dt(a) for a in
                                                   (time, amplitude, wavelength, speed, damping))
    dx = rest[:, 0] - dt(source[0])
    dy = rest[:, 1] - dt(source[1])
    r = np.sqrt(dx * dx + dy * dy)
    k = dt(2.0 * np.pi) / wavelength
    front = speed * time
    inside = r < front
    phase = k * (r - front)
    env = amplitude * np.exp(-damping * r)
    sp, cp = np.sin(phase), np.cos(phase)
    h = np.where(inside, env * sp, dt(0))
    dhdr = np.where(inside, env * (k * cp - damping * sp), dt(0))
    with np.errstate(invalid="ignore", divide="ignore"):
        gx = np.where(r > 0, dhdr * dx / r, dt(0))
        gy = np.where(r > 0, dhdr * dy / r, dt(0))
    length = np.sqrt(gx * gx + gy * gy + dt(1))
    normal = np.stack([-gx / length, -gy / length, dt(1) / length], axis=1)
    position = rest.copy()
    position[:, 2] = rest[:, 2] + h
    return position, normal
