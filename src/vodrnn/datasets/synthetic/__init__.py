"""Synthetic KITTI: a procedural street world rendered along real KITTI trajectories.

Public API:

- :func:`load_kitti_trajectory` -- the shipped ground truth of KITTI 00-10.
- :func:`render_sequence` -- stream (image, T_wc) without touching disk.
- :func:`write_sequence` -- write a sequence in KITTI layout.
- :class:`Nuisances`, :data:`DEFAULT`, :data:`NONE`, :func:`load_nuisances` -- imaging errors.
- :class:`StreetRenderer` -- the renderer behind both, for frame-by-frame use.
- :func:`require_renderer` -- fail early (one line, with the install command) without EGL.
"""

from vodrnn.datasets.synthetic.nuisances import DEFAULT, NONE, Nuisances, load_nuisances
from vodrnn.datasets.synthetic.renderer import INSTALL_COMMAND, RendererUnavailableError, require_renderer
from vodrnn.datasets.synthetic.stream import StreetRenderer, render_sequence
from vodrnn.datasets.synthetic.trajectories import KITTI_TRAJECTORIES, load_kitti_trajectory
from vodrnn.datasets.synthetic.writer import write_sequence

__all__ = [
    "DEFAULT", "INSTALL_COMMAND", "KITTI_TRAJECTORIES", "NONE", "Nuisances", "RendererUnavailableError",
    "StreetRenderer", "load_kitti_trajectory", "load_nuisances", "render_sequence", "require_renderer",
    "write_sequence",
]
