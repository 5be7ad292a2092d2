"""``xbridge benchmark``: every model against published muscle experiments (ROS-free).

Layer: between ``experiments`` and ``fitting`` (imports core, runtime, experiments only).
One concern per module:

* :mod:`.muscle` -- the cat soleus of the experiments (architecture, tendon).
* :mod:`.protocols` -- each experiment's path-length and activation waveforms.
* :mod:`.identification` -- Welch spectra, spring-damper fit, VAF.
* :mod:`.models` -- adapters: the cross-bridge model (preset or params file, rigid tendon
  as one HalfSarcomereBatch, elastic tendon through core.mtu), the DeGroote-Fregly Hill
  muscle (core.hill) and MuJoCo's muscle (mju_muscleGain / mju_muscleBias).
* :mod:`.data` -- the small derived data tables in ``data/`` (headers name their source).
* :mod:`.kirsch`, :mod:`.herzog_leonard`, :mod:`.guards`, :mod:`.short_range`,
  :mod:`.leonard2010` -- one experiment each: simulate, score.
* :mod:`.run` -- the registry and :func:`run_benchmark`; :mod:`.report` -- JSON,
  markdown scoreboard, figures.

From Python::

    from xbridge_ros.benchmark import run_benchmark
    summary = run_benchmark(["kirsch1994"], ["thesis", "hill"], out_dir=None, quick=True)
    summary["experiments"]["kirsch1994"]["models"]["thesis"]["scores"]
"""

from .errors import BenchmarkError
from .run import EXPERIMENTS, list_experiments, resolve_model, run_benchmark

__all__ = ["BenchmarkError", "EXPERIMENTS", "list_experiments", "resolve_model",
           "run_benchmark"]
