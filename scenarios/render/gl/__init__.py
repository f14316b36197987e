"""The cameras drawn with moderngl: RGB, metric planar depth and the 9 classes in one pass.

The renderer draws a description, never a world (:mod:`scenarios.core.drawing`): a
:class:`GLScene` is built from a scene drawing and renders moments of it. Its rooms:

- :mod:`~scenarios.render.gl.context`: the one headless EGL context of the process;
- :mod:`~scenarios.render.gl.programs`: the programs by typed key, their GLSL sources
  (package data: ``shaders/*.glsl``);
- :mod:`~scenarios.render.gl.meshes` and :mod:`~scenarios.render.gl.matrices`;
- :mod:`~scenarios.render.gl.shadowmaps`: the sun's shadow maps;
- :mod:`~scenarios.render.gl.lights`: a condition's uniforms, the streetlights' map, the
  ego's beams, the lens drops;
- :mod:`~scenarios.render.gl.scene`: :class:`GLScene`.

Which renderer draws a world's cameras is chosen in one place, :mod:`scenarios.render.choice`.
"""

from scenarios.render.gl.context import GLUnavailable, gl_available, gl_error
from scenarios.render.gl.scene import GLScene

__all__ = ["GLScene", "GLUnavailable", "gl_available", "gl_error"]
