"""The thesis's experiments and the extension experiments, with their figures (no ROS).

One concern per module:

* :mod:`.thesis` -- the thesis's experiments from their protocol files: the entry
  (``run_experiment``, ``run_all``) and the files they write; re-exports the three below;
* :mod:`.protocol_run` -- a protocol's variants as one batch, their readouts, the
  progress bar;
* :mod:`.thesis_analyses` -- the summary figures of each experiment (``ANALYSES``);
* :mod:`.thesis_figures` -- their plots (``PLOTS``);
* :mod:`.steady_state` -- steady-state force-velocity by long ramps, steady Vmax;
* :mod:`.workloop` -- work loops and the extension figures;
* :mod:`.spindle` -- the spindle experiment.
"""
