"""The drift-reducing network and its siblings: learned corrections of the VO rotation increments.

Modules: :mod:`~vodrnn.drnn.inputs` (inputs and targets from a VO log and ground
truth), :mod:`~vodrnn.drnn.lmbr` (Levenberg-Marquardt with Bayesian
regularisation), :mod:`~vodrnn.drnn.model` (the MLP, :class:`DRNN`),
:mod:`~vodrnn.drnn.correctors` (the corrector family and its registry),
:mod:`~vodrnn.drnn.correct` (corrected trajectories) and
:mod:`~vodrnn.drnn.protocol` (run folders: what ``vodrnn train`` / ``correct`` do).
"""
