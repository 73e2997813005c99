"""Rendering: the second pass of the FBO particle system (headless ModernGL on EGL).

API the engine/CLI calls::

    from streamsim.render import FrameRenderer, PackRender, write_png, write_video

    r = FrameRenderer(width, height,
                      camera=None | dict(eye=, target=, up=, fov_deg=),   # None: auto framing
                      light=None | dict(direction=, colour=, ambient=, diffuse=,
                                        specular=, shininess=),
                      colour_by="speed" | "age" | attribute,   # picks the default range
                      colour_range=None | (lo, hi),
                      radius=0.02,                              # world units
                      planes=[(point, normal), ...],
                      spheres=[(centre, radius, inside), ...],
                      # optional: ctx=, bounds=(lo3, hi3), background=(r, g, b),
                      #           surface_normal_weight=0.75, colour_map="viridis"
                      )
    img = r.render(rgba, normals)   # rgba (n,4) float32 from PackRender; normals (n,4)|(n,3)|None
                                    # -> (H, W, 3) uint8, rows top-down
    r.timings                       # {"upload_s", "draw_s", "read_s", "frames"} accumulated
    r.release()

    write_png(frame_path(folder, k), img)           # frames/frame_00000.png, atomic
    write_video("out.mp4" | "out.gif", folder_or_list, fps)

Creating a ``FrameRenderer`` creates the GL context (``context.create_context``);
importing this package does not import moderngl. Without EGL it raises
``streamsim.errors.RenderUnavailable`` (exit 2). See docs/RENDERING.md.
"""
from streamsim.render.pack import PackRender
from streamsim.render.renderer import FrameRenderer
from streamsim.render.video import frame_path, progress, write_png, write_video

__all__ = ["FrameRenderer", "PackRender", "frame_path", "progress", "write_png", "write_video"]
