"""The render pass: pack_render / morph / wave against numpy, and the GL renderer.

GL tests take the ``gl`` fixture (tests/conftest.py), which owns the one
headless EGL context, skips with the reason where EGL is missing, and asserts
``ctx.error == "GL_NO_ERROR"`` before and after each test; the tests assert it
after their own drawing too. Pixel positions are computed here with numpy from
the renderer's camera matrices, not by the renderer.
"""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from streamsim.core.passes.base import StepUniforms
from streamsim.core.state import AttributeSpec, DeviceState
from streamsim.errors import RenderUnavailable
from streamsim.families.kinematic import reference as kref
from streamsim.families.kinematic.passes import ATTRIBUTES, Morph, Wave
from streamsim.render import colormap
from streamsim.render.camera import auto_frame, look_at, perspective
from streamsim.render.pack import PackRender
from streamsim.render.reference import DEAD
from streamsim.render.reference import pack_render as pack_reference

PRECISIONS = ["float32", "float64"]
EPS32 = float(np.finfo(np.float32).eps)


def need_precision(device, precision):
    if precision == "float64" and not device.info.fp64:
        pytest.skip("device has no fp64")


def rel_norm(got, want):
    return np.linalg.norm(got - want) / np.linalg.norm(want)


# --- pack_render ----------------------------------------------------------------
LIFE_SPECS = [AttributeSpec("position", 3), AttributeSpec("velocity", 3), AttributeSpec("age"),
              AttributeSpec("lifetime"), AttributeSpec("births", kind="uint32"),
              AttributeSpec("normal", 3)]


def make_state(cl_ctx, queue, specs, precision, arrays):
    n = len(next(iter(arrays.values())))
    state = DeviceState(cl_ctx, queue, n, specs, precision)
    for name, arr in arrays.items():
        state.upload(name, arr)
    return state


def life_arrays(n, precision, seed=0):
    rng = np.random.default_rng(seed)
    real = np.float32 if precision == "float32" else np.float64
    lifetime = rng.uniform(0.5, 2.0, n).astype(real)
    age = rng.uniform(-0.3, 2.0, n).astype(real)
    age[:5] = [0.0, -0.0, lifetime[2], np.nextafter(lifetime[3], real(0)), -1e-9]   # the edges
    births = rng.integers(0, 4, n).astype(np.uint32)
    births[:5] = 1
    normal = rng.normal(size=(n, 3))
    return {"position": rng.normal(size=(n, 3)).astype(real),
            "velocity": rng.normal(size=(n, 3)).astype(real) * 3,
            "age": age, "lifetime": lifetime, "births": births,
            "normal": (normal / np.linalg.norm(normal, axis=1, keepdims=True)).astype(real)}


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("colour_by", ["speed", "age", "position.z", "lifetime"])
def test_pack_render_matches_numpy(device, cl_ctx, queue, precision, colour_by):
    need_precision(device, precision)
    n = 1000   # not a multiple of common local sizes: the bounds check is exercised
    arrays = life_arrays(n, precision)
    state = make_state(cl_ctx, queue, LIFE_SPECS, precision, arrays)
    pack = PackRender.for_specs(LIFE_SPECS, colour_by=colour_by)
    assert pack.has_lifetime and pack.has_normal
    pack.build(cl_ctx, precision)
    pack.enqueue(queue, state, StepUniforms(0.01, 0.0, 0))
    rgba, normals = pack.download(queue, state)

    name, _, comp = colour_by.partition(".")
    colour = arrays[name][:, "xyz".index(comp)] if comp else arrays.get(name)
    want = pack_reference(arrays["position"], arrays["velocity"], arrays["age"],
                          arrays["lifetime"], arrays["births"], colour=colour, colour_by=name)
    assert rgba.dtype == np.float32 and rgba.shape == (n, 4)
    # Positions and attributes are plain float32 casts of the same values: exact.
    np.testing.assert_array_equal(rgba[:, :3], want[:, :3])
    dead = want[:, 3] == DEAD
    assert 0 < dead.sum() < n and list(dead[:5]) == [False, False, True, False, True]
    np.testing.assert_array_equal(rgba[:, 3] == DEAD, dead)
    # speed: sqrt (<= 3 ulp in OpenCL) after exact-order products; age: division
    # (<= 2.5 ulp); in float64 both round once more to float32: 4 float32 ulps covers all.
    np.testing.assert_allclose(rgba[~dead, 3], want[~dead, 3], rtol=4 * EPS32, atol=0)
    np.testing.assert_array_equal(normals[:, :3], arrays["normal"].astype(np.float32))
    np.testing.assert_array_equal(normals[:, 3], 0.0)


def test_pack_render_without_lifetimes(cl_ctx, queue):
    specs = [AttributeSpec("position", 3), AttributeSpec("velocity", 3)]
    arrays = {k: v for k, v in life_arrays(100, "float32").items() if k in ("position", "velocity")}
    state = make_state(cl_ctx, queue, specs, "float32", arrays)
    pack = PackRender.for_specs(specs)
    assert not pack.has_lifetime and pack.writes_scratch == ("render_rgba",)
    pack.build(cl_ctx, "float32")
    pack.enqueue(queue, state, StepUniforms(0.01, 0.0, 0))
    rgba, normals = pack.download(queue, state)
    assert normals is None and np.all(rgba[:, 3] >= 0)
    np.testing.assert_allclose(rgba[:, 3], np.linalg.norm(arrays["velocity"], axis=1),
                               rtol=4 * EPS32)   # sqrt <= 3 ulp, + products/sums order


# --- kinematic passes ------------------------------------------------------------
def run_kinematic(cl_ctx, queue, pss, rest, precision, time, dt=0.01):
    real = np.float32 if precision == "float32" else np.float64
    rest = rest.astype(real)
    state = make_state(cl_ctx, queue, list(ATTRIBUTES), precision, {"rest": rest})
    pss.build(cl_ctx, precision)
    pss.enqueue(queue, state, StepUniforms(dt, time - dt, 0))   # writes the state at time
    state.swap(pss.writes)
    return rest.astype(np.float64), state.download("position"), state.download("normal")


# float32: sin/cos <= 4 ulp, pi and the products rounded once each; the errors
# are ~1e-7 relative (measured), 2e-6 leaves a margin. float64: measured ~5e-17, 1e-14.
KIN_TOL = {"float32": 2e-6, "float64": 1e-14}


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("time", [0.0, 0.3, 1.0, 1.7, -0.4, 5.5])
def test_morph_matches_numpy(device, cl_ctx, queue, precision, time):
    need_precision(device, precision)
    rest = kref.square_grid(33, 31)
    rest64, pos, nrm = run_kinematic(cl_ctx, queue, Morph(), rest, precision, time)
    want_pos, want_nrm = kref.morph(rest64, time)
    assert rel_norm(pos, want_pos) < KIN_TOL[precision]
    assert rel_norm(nrm, want_nrm) < KIN_TOL[precision]


def test_morph_reference_endpoints():
    rest = kref.square_grid(16, 16)
    pos, nrm = kref.morph(rest, 0.0)                      # blend 1: the flat square
    np.testing.assert_allclose(pos, rest, atol=1e-15)
    np.testing.assert_allclose(nrm, np.tile([0.0, 0.0, 1.0], (len(rest), 1)), atol=1e-15)
    pos, nrm = kref.morph(rest, 1.0)                      # blend 0: the unit sphere
    np.testing.assert_allclose(np.linalg.norm(pos, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(nrm, pos, atol=1e-14)
    assert kref.morph_blend(2.0) == 1.0 and kref.morph_blend(-1.0) == 0.0


WAVE = dict(amplitude=0.08, wavelength=0.3, speed=0.6, damping=0.8, source=(0.13, -0.07))


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize("time", [0.4, 1.3])
def test_wave_matches_numpy(device, cl_ctx, queue, precision, time):
    need_precision(device, precision)
    rest = kref.square_grid(40, 36, z=0.25)
    rest64, pos, nrm = run_kinematic(cl_ctx, queue, Wave(**WAVE), rest, precision, time)
    want_pos, want_nrm = kref.wave(rest64, time, **WAVE)
    # Phases reach k (r - c t) ~ 25 rad, whose float32 rounding (~25 * 6e-8) scales the
    # error of h and of the slope: 5x the morph tolerance.
    tol = 5 * KIN_TOL[precision]
    assert rel_norm(pos, want_pos) < tol
    assert rel_norm(nrm, want_nrm) < tol
    assert np.ptp(want_pos[:, 2]) > 0.05          # the wave is really there


def test_wave_reference_normal_is_the_surface_gradient():
    rest = kref.square_grid(30, 30)
    t, h = 1.1, 1e-6
    pos, nrm = kref.wave(rest, t, **WAVE)
    shift = rest + [h, 0.0, 0.0]
    dzdx = (kref.wave(shift, t, **WAVE)[0][:, 2] - pos[:, 2]) / h
    shift = rest + [0.0, h, 0.0]
    dzdy = (kref.wave(shift, t, **WAVE)[0][:, 2] - pos[:, 2]) / h
    fd = np.stack([-dzdx, -dzdy, np.ones_like(dzdx)], 1)
    fd /= np.linalg.norm(fd, axis=1, keepdims=True)
    r = np.hypot(rest[:, 0] - WAVE["source"][0], rest[:, 1] - WAVE["source"][1])
    away = np.abs(r - WAVE["speed"] * t) > 1e-3          # the slope jumps at the front
    # Forward differences: error ~ h * h'' ~ 1e-6 * k^2 A ~ 4e-5.
    np.testing.assert_allclose(nrm[away], fd[away], atol=2e-4)


# --- camera ------------------------------------------------------------------------
def test_camera_matrices():
    eye, target = np.array([1.0, -2.0, 0.5]), np.array([0.2, 0.3, -0.1])
    v = look_at(eye, target, (0, 0, 1))
    np.testing.assert_allclose(v @ [*eye, 1], [0, 0, 0, 1], atol=1e-14)
    d = np.linalg.norm(target - eye)
    np.testing.assert_allclose(v @ [*target, 1], [0, 0, -d, 1], atol=1e-14)
    np.testing.assert_allclose(v[:3, :3] @ v[:3, :3].T, np.eye(3), atol=1e-14)
    p = perspective(50.0, 1.5, 0.1, 10.0)
    for z, ndc_z in ((-0.1, -1.0), (-10.0, 1.0)):          # near -> -1, far -> +1
        c = p @ [0, 0, z, 1]
        assert c[2] / c[3] == pytest.approx(ndc_z)
    y = 3.0 * math.tan(math.radians(25.0))                   # on the top edge of the view
    c = p @ [y * 1.5, y, -3.0, 1]
    np.testing.assert_allclose(c[:2] / c[3], [1.0, 1.0])


def test_auto_frame_fits_points():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(500, 3)) * [2.0, 0.5, 1.0] + [5.0, -1.0, 2.0]
    for aspect in (0.5, 1.0, 2.0):
        cam = auto_frame(pts, aspect=aspect)
        c = np.c_[pts, np.ones(len(pts))] @ (cam.projection(aspect) @ cam.view()).T
        ndc = c[:, :3] / c[:, 3:]
        assert np.all(np.abs(ndc) < 1.0) and np.all(c[:, 3] > 0)


# --- colour map ------------------------------------------------------------------------
def test_colour_map_ends_are_viridis():
    import matplotlib

    vir = matplotlib.colormaps["viridis"]
    np.testing.assert_allclose(colormap.map_values([-1.0, 0.0], 0, 1), [vir(0.0)[:3]] * 2,
                               atol=1e-6)
    np.testing.assert_allclose(colormap.map_values([1.0, 7.0], 0, 1), [vir(1.0)[:3]] * 2,
                               atol=1e-6)


# --- GL -------------------------------------------------------------------------------
def renderer(gl, width=96, height=96, **kw):
    from streamsim.render import FrameRenderer

    return FrameRenderer(width, height, ctx=gl, **kw)


def pixel_of(r, x):
    """(column, row) of a world point's projection, rows top-down, from r's matrices."""
    view, proj = r.matrices()
    c = proj @ view @ np.append(x, 1.0)
    ndc = c[:3] / c[3]
    return (ndc[0] + 1) / 2 * r.width, (1 - ndc[1]) / 2 * r.height, c[3]


def background_u8(r):
    return np.round(np.asarray(r.background) * 255)


def is_background(img, r):
    return np.all(np.abs(img.astype(int) - background_u8(r)) <= 1, axis=-1)


CAM = dict(eye=(1.3, -2.7, 1.1), target=(0.1, 0.2, 0.05), up=(0, 0, 1), fov_deg=35)


def headlight(cam=CAM):
    return dict(direction=tuple(np.subtract(cam["eye"], cam["target"])))


def test_single_particle_lights_its_projected_pixel(gl):
    x = np.array([0.3, 0.1, 0.25])
    radius = 0.25
    r = renderer(gl, 160, 120, camera=CAM, light=headlight(), radius=radius,
                 colour_range=(0, 1))
    img = r.render(np.array([[*x, 0.5]], np.float32))
    assert gl.error == "GL_NO_ERROR"
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    col, row, w = pixel_of(r, x)
    rpx = radius * r.matrices()[1][1, 1] * r.height / 2 / w   # sprite radius in pixels
    assert 10 < rpx < 30
    yy, xx = np.mgrid[0:r.height, 0:r.width]
    dist = np.hypot(xx + 0.5 - col, yy + 0.5 - row)             # from pixel centres
    bg = is_background(img, r)
    assert not bg[int(row), int(col)]
    # Pixels are lit by their centres; the point size is quantised to 0.1 px
    # (GL_POINT_SIZE_GRANULARITY on llvmpipe) and the matrices are float32 on the GPU:
    # the disc edge is within 1 px of the numpy circle (a 10% size error is ~1.5 px).
    assert np.all(bg[dist > rpx + 1.0])
    assert not np.any(bg[dist < rpx - 1.0])
    r.release()


def test_dead_particles_are_not_drawn(gl):
    r = renderer(gl, camera=CAM, radius=0.2, colour_range=(0, 1))
    img = r.render(np.array([[0.1, 0.2, 0.05, DEAD], [0.0, 0.0, 0.0, DEAD]], np.float32))
    assert gl.error == "GL_NO_ERROR"
    assert np.all(is_background(img, r))
    r.release()


@pytest.mark.parametrize("near_value", [0.0, 1.0])
@pytest.mark.parametrize("near_first", [True, False])
def test_nearer_of_two_overlapping_particles_wins(gl, near_value, near_first):
    far = np.array([0.1, 0.2, 0.05])
    near = far + 0.4 * (np.asarray(CAM["eye"]) - far)             # on the same line of sight
    rows = [[*near, near_value], [*far, 1.0 - near_value]]
    r = renderer(gl, camera=CAM, light=dict(headlight(), specular=0.0), radius=0.1,
                 colour_range=(0, 1))
    img = r.render(np.array(rows if near_first else rows[::-1], np.float32))
    assert gl.error == "GL_NO_ERROR"
    col, row, _ = pixel_of(r, near)
    red, green, blue = img[int(row), int(col)].astype(int)
    # No highlight: the centre is the albedo. viridis(1) is yellow (0.99, 0.91, 0.14),
    # viridis(0) dark purple (0.27, 0.00, 0.33).
    if near_value == 1.0:
        assert green > 180 and red > blue + 100
    else:
        assert green < 20 and blue > red
    r.release()


def test_impostor_depth_is_the_sphere_surface(gl):
    # A particle sunk 0.2 below a ground plane, seen from straight above: only the cap
    # that pokes out (radius sqrt(0.5^2 - 0.2^2) = 0.458) shows; a flat sprite at the
    # centre's depth would be hidden entirely.
    cam = dict(eye=(0.0, 0.0, 6.0), target=(0.0, 0.0, 0.0), up=(0, 1, 0), fov_deg=30)
    r = renderer(gl, 128, 128, camera=cam, light=headlight(cam), radius=0.5,
                 colour_range=(0, 1), planes=[((0, 0, 0), (0, 0, 1))])
    centre = np.array([0.0, 0.0, -0.2])
    img = r.render(np.array([[*centre, 1.0]], np.float32)).astype(int)
    assert gl.error == "GL_NO_ERROR"
    yellow = (img[..., 0] - img[..., 2]) > 60                     # the plane is grey
    col, row, w = pixel_of(r, np.zeros(3))
    px_per_unit = r.matrices()[1][1, 1] * r.height / 2 / 6.0
    yy, xx = np.mgrid[0:r.height, 0:r.width]
    dist = np.hypot(xx + 0.5 - col, yy + 0.5 - row) / px_per_unit  # world units on z=0
    cap = math.sqrt(0.5 ** 2 - 0.2 ** 2)
    # 2 px of rasterisation and perspective slack (the cap is nearer than z=0).
    slack = 2.0 / px_per_unit
    assert np.all(yellow[dist < cap - slack])
    assert not np.any(yellow[dist > cap + slack])
    r.release()


@pytest.mark.parametrize("light", [(1.0, 0.0, 0.6), (0.0, 1.0, 0.6), (-0.7, -0.7, 0.8)])
def test_brightest_pixel_lies_toward_the_light(gl, light):
    # Eye on +z looking at the origin with y up: eye space axes are the world axes.
    cam = dict(eye=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0), up=(0, 1, 0), fov_deg=30)
    r = renderer(gl, 128, 128, camera=cam, light=dict(direction=light), radius=0.5,
                 colour_range=(0, 1))
    img = r.render(np.array([[0.0, 0.0, 0.0, 0.5]], np.float32))
    assert gl.error == "GL_NO_ERROR"
    lum = img.astype(float) @ [0.2126, 0.7152, 0.0722]
    col, row, _ = pixel_of(r, np.zeros(3))
    yy, xx = np.nonzero(lum >= lum.max() - 1.0)        # the highlight may saturate: centroid
    offset = np.array([xx.mean() + 0.5 - col, row - (yy.mean() + 0.5)])   # y up
    # Blinn-Phong peaks where the normal is the half vector H = normalize(L + V), V ~ +z.
    h = np.asarray(light) / np.linalg.norm(light) + [0.0, 0.0, 1.0]
    assert np.linalg.norm(offset) > 3.0
    assert offset @ h[:2] / (np.linalg.norm(offset) * np.linalg.norm(h[:2])) > 0.95
    # and the side away from the light is darker than the side toward it
    far_side = lum[int(row + offset[1]), int(col - offset[0])]
    assert far_side < lum.max() - 50
    r.release()


def test_colour_map_range_on_the_gpu(gl):
    # Ambient-only light: the fragment is exactly the colour map's sRGB (gamma round trip).
    r = renderer(gl, camera=CAM, radius=0.15, colour_range=(2.0, 4.0),
                 light=dict(ambient=1.0, diffuse=0.0, specular=0.0))
    x = np.array([0.1, 0.2, 0.05])
    img = r.render(np.array([[*x, 2.6]], np.float32))
    assert gl.error == "GL_NO_ERROR"
    col, row, _ = pixel_of(r, x)
    want = colormap.map_values(0.3, 0, 1) * 255
    # 8-bit output plus float pow() round trip: within 2 levels.
    np.testing.assert_allclose(img[int(row), int(col)], want, atol=2.0)
    r.release()


def test_scene_with_geometry_normals_and_auto_frame(gl, tmp_path):
    from streamsim.render import write_png

    rest = kref.square_grid(64, 64)
    pos, nrm = kref.morph(rest, 0.5)
    rgba = np.c_[pos, pos[:, 2]].astype(np.float32)
    r = renderer(gl, 120, 90, radius=0.03, colour_by="position.z",
                 planes=[((0, 0, -1.2), (0, 0, 1)), ((0, 3, 0), (0, 1, 0))],
                 spheres=[((1.5, 0.5, -0.7), 0.4, False), ((0, 0, 0), 3.0, True)])
    img = r.render(rgba, nrm)
    assert gl.error == "GL_NO_ERROR"
    assert r.colour_range == (pytest.approx(pos[:, 2].min(), abs=1e-6),
                              pytest.approx(pos[:, 2].max(), abs=1e-6))
    # every particle is in the auto-framed view
    col, row, _ = pixel_of(r, pos[0])
    assert 0 <= col < r.width and 0 <= row < r.height
    assert (~is_background(img, r)).mean() > 0.3
    write_png(tmp_path / "frame_00000.png", img)
    assert (tmp_path / "frame_00000.png").stat().st_size > 0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temp left
    assert r.timings["frames"] == 1
    r.release()


# --- without EGL ---------------------------------------------------------------------
def test_missing_egl_raises_render_unavailable(monkeypatch):
    from streamsim.render.context import create_context

    monkeypatch.setenv("GLCONTEXT_LINUX_LIBEGL", "/nonexistent/libEGL.so.1")
    with pytest.raises(RenderUnavailable, match=r"^rendering needs headless OpenGL 3\.3 "
                                                r"through EGL \(libEGL \+ Mesa\): .+") as err:
        create_context()
    assert "\n" not in str(err.value) and err.value.exit_code == 2


def test_import_does_not_create_gl():
    code = ("import sys, streamsim.render, streamsim.render.renderer; "
            "sys.exit('moderngl' in sys.modules or 'matplotlib' in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True, env=os.environ.copy(), timeout=60)


# --- frames and videos -------------------------------------------------------------------
def test_write_png_and_videos(tmp_path):
    import imageio.v2 as iio2
    import imageio.v3 as iio

    from streamsim.render import frame_path, write_png, write_video

    frames = tmp_path / "frames"
    for k in range(3):
        img = np.zeros((33, 47, 3), np.uint8)   # odd sizes: the MP4 writer pads to even
        img[:, : 10 * (k + 1)] = (200, 80, 40)
        write_png(frame_path(frames, k), img)
    assert sorted(p.name for p in frames.iterdir()) == [f"frame_0000{k}.png" for k in range(3)]
    np.testing.assert_array_equal(iio.imread(frames / "frame_00002.png"), img)
    gif = write_video(tmp_path / "out.gif", frames, fps=10)
    assert iio.imread(gif, index=None).shape[0] == 3
    from PIL import Image

    with Image.open(gif) as im:
        assert im.info["duration"] == 100 and im.info["loop"] == 0   # ms per frame at 10 fps
    mp4 = write_video(tmp_path / "out.mp4", frames, fps=10)
    with iio2.get_reader(mp4, format="FFMPEG") as reader:
        assert sum(1 for _ in reader) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames", "out.gif", "out.mp4"]
