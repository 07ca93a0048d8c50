"""Monocular visual odometry (the paper's feature-based pipeline).

Modules, in data-flow order:

* :mod:`~vodrnn.vo.config` -- :class:`VOConfig` and the named ``PRESETS``;
* :mod:`~vodrnn.vo.features` -- feature back ends (KLT, ORB, AKAZE, SIFT; SURF is
  patented and not in the PyPI OpenCV wheels) giving correspondences per frame pair;
* :mod:`~vodrnn.vo.matching` -- mutual nearest-neighbour descriptor matching;
* :mod:`~vodrnn.vo.motion` -- five-point essential matrix with MSAC, ``recoverPose``;
* :mod:`~vodrnn.vo.threeview` -- the three-view check: frame k posed on the previous pair's points;
* :mod:`~vodrnn.vo.scale` -- scale providers (ground truth in the paper protocol) and the
  online camera-height scale with its speed filter;
* :mod:`~vodrnn.vo.ground` -- the road plane of a frame pair and the metric step length;
* :mod:`~vodrnn.vo.road` -- extra road corners tracked for the camera-height scale;
* :mod:`~vodrnn.vo.pipeline` -- :class:`MonocularVO` (``step`` online, ``run`` on a sequence);
* :mod:`~vodrnn.vo.log` -- :class:`VOLog`, the per-sequence result on disk.

Runs over whole sequences, cached in a run folder, are the VO stage of :mod:`vodrnn.run.vo`.

Nothing is imported here so that reading a log does not load OpenCV.
"""
