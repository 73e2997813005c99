"""The headless OpenGL context: a standalone ModernGL context on EGL.

Created only when rendering is asked for: ``moderngl`` is imported inside
``create_context`` and nowhere at module level, so a run without rendering
never loads libEGL/libGL or makes a GL context. No display or window is used.

Any failure (moderngl missing, libEGL missing, no EGL device, GL < 3.3)
becomes ``RenderUnavailable`` with a one-line reason, which the CLI prints
and exits 2 on. ``GLCONTEXT_LINUX_LIBEGL`` / ``GLCONTEXT_LINUX_LIBGL`` (read by
glcontext) choose other libraries; pointing them at a missing file is how the
tests simulate a machine without EGL.
"""
from __future__ import annotations

from streamsim.errors import RenderUnavailable

GL_REQUIRE = 330
MESSAGE = "rendering needs headless OpenGL 3.3 through EGL (libEGL + Mesa): "


def create_context(require: int = GL_REQUIRE):
    """A new standalone ModernGL context on EGL, or RenderUnavailable."""
    try:
        import moderngl
    except ImportError as exc:
        raise RenderUnavailable(MESSAGE + f"cannot import moderngl ({exc})") from None
    try:
        return moderngl.create_standalone_context(backend="egl", require=require)
    except Exception as exc:  # glcontext raises bare Exception/ValueError with a message
        text = str(exc).strip()
        reason = text.splitlines()[0] if text else type(exc).__name__
        raise RenderUnavailable(MESSAGE + reason) from None


def describe(ctx) -> str:
    """'renderer / version' of a context, for run.json and logs."""
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} / {info.get('GL_VERSION', '?')}"
