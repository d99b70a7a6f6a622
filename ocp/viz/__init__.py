"""Seeing and sharing a plan: animations, the self-contained viewer page, exports for robot software.

A leaf of the package: nothing in the planner imports it. Its modules take a
:class:`~ocp.plan.plan.Plan` (a plan directory read by ``Plan.read``, or a
:class:`~ocp.plan.result.Result` by ``Plan.from_result``), re-simulate the motion with the
independent simulator and draw or write what it finds:

* :mod:`ocp.viz.frames`: the plan's re-simulated motion and each frame's world geometry (numpy
  only);
* :mod:`ocp.viz.animation`: GIF (Pillow) and MP4 (ffmpeg) movies drawn with matplotlib;
* :mod:`ocp.viz.page`: one HTML file with a WebGL view (the vendored three.js), curves and summary,
  for one plan or several side by side;
* :mod:`ocp.viz.export`: ``trajectory_msgs/JointTrajectory``-shaped YAML and NPZ arrays.

Heavy imports (matplotlib, PIL, imageio-ffmpeg) stay inside the functions that use them.
"""
