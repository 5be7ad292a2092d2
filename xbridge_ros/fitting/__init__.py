"""Fitting the half-sarcomere model to data (no ROS): ``xbridge fit`` and its API.

One concern per module:

* :mod:`.spec` -- the YAML fit spec (parameters, bounds, log scaling, targets, options);
* :mod:`.targets` -- targets and the protocol that measures each in the model;
* :mod:`.objective` -- residuals of a whole population as one batch;
* :mod:`.global_` -- differential evolution (vectorised, seeded);
* :mod:`.local` -- least_squares with bounds, robust loss and Jacobian uncertainty;
* :mod:`.distributed` -- the same evaluations on a Dask cluster;
* :mod:`.report` -- params YAML, report JSON, PNG, progress lines;
* :mod:`.run` -- the fit as a whole (:func:`fit`);
* :mod:`.sweep` -- parameter sweeps of experiments (``xbridge experiment --sweep``);
* :mod:`.curves` -- steady-state force-velocity and the preset's figures.

Quick use::

    from xbridge_ros.fitting import load_spec, fit
    report = fit(load_spec("config/fits/skeletal_fast_2state.yaml"), "out/")
"""

from .errors import FitError
from .run import fit
from .spec import FitSpec, load_spec, spec_from_dict

__all__ = ["FitError", "FitSpec", "fit", "load_spec", "spec_from_dict"]
