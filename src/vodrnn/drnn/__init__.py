"""The drift-reducing network and its siblings: learned corrections of the VO rotation increments.

Modules: :mod:`~vodrnn.drnn.inputs` (inputs and targets from a VO log and ground
truth), :mod:`~vodrnn.drnn.lmbr` (Levenberg-Marquardt with Bayesian
regularisation), :mod:`~vodrnn.drnn.model` (the MLP, :class:`DRNN`),
:mod:`~vodrnn.drnn.correctors` (the corrector family and its registry) and
:mod:`~vodrnn.drnn.correct` (corrected trajectories).  Training and correction over
a run folder are stages of :mod:`vodrnn.run`.
"""
