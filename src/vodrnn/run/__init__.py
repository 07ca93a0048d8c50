"""The run layer: the run folder, its one cache rule, the image sources and the stages.

Modules, in data-flow order (see ``docs/architecture.md``):

* :mod:`~vodrnn.run.config` -- the typed experiment configuration, checked when read;
* :mod:`~vodrnn.run.sources` -- where a run's sequences come from (a KITTI folder, a
  synthetic stream), opened and checked once;
* :mod:`~vodrnn.run.layout` -- :class:`RunFolder`, every path of a run folder;
* :mod:`~vodrnn.run.cache` -- content fingerprints and the notices of rebuilt artefacts;
* :mod:`~vodrnn.run.vo`, :mod:`~vodrnn.run.train`, :mod:`~vodrnn.run.correct`,
  :mod:`~vodrnn.run.evaluate` -- the stages, called by the experiment, the demo, the
  CLI and the benchmarks alike.

Nothing is imported here, so that importing one module loads only what it needs.
"""
