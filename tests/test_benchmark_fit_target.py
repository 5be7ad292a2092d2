"""``kind: benchmark`` fit targets: the benchmark's cells inside ``xbridge fit``."""

from __future__ import annotations

import numpy as np
import pytest

from xbridge_ros.benchmark import kirsch
from xbridge_ros.benchmark.models import resolve_model
from xbridge_ros.fitting import FitError
from xbridge_ros.fitting.objective import Objective
from xbridge_ros.fitting.spec import spec_from_dict


def spec(target: dict, dt_s: float = 1e-4):
    return spec_from_dict({
        "name": "t", "base": {"preset": "skeletal_fast_2state"}, "dt_s": dt_s,
        "parameters": {"attach_rate_per_s": {"start": 106.1415985968332, "min": 50,
                                             "max": 300, "log": True}},
        "targets": [target]})


def test_fit_cells_parse_and_name():
    s = spec({"kind": "benchmark", "experiment": "kirsch1994", "cells": "fit"})
    t = s.targets[0]
    assert t.name == "benchmark_kirsch1994" and t.n_points == 2 * 4  # 0.8 mm 35 Hz x 4 F
    s = spec({"kind": "benchmark", "experiment": "herzog_leonard2002"})
    assert s.targets[0].n_points > 1000


@pytest.mark.parametrize("target,match", [
    ({"kind": "benchmark", "experiment": "kirsch1994", "cells": "all"},
     "is a validation cell of kirsch1994"),
    ({"kind": "benchmark", "experiment": "kirsch1994", "cells": [[1.6, 15, 5.0]]},
     "is a validation cell of kirsch1994"),
    ({"kind": "benchmark", "experiment": "herzog_leonard2002", "cells": [3]},
     "is a validation cell of herzog_leonard2002"),
    ({"kind": "benchmark", "experiment": "leonard2010"}, "is not a benchmark fit target"),
    ({"kind": "benchmark", "experiment": "kirsch1994", "cells": [[0.8, 90, 5.0]],
      "allow_validation": True}, "has no stiffness data"),
    ({"kind": "benchmark", "experiment": "kirsch1994", "allow_validation": "yes"},
     "allow_validation must be true or false"),
    ({"kind": "benchmark", "experiment": "kirsch1994", "cell": "fit"}, "unknown key(s) cell"),
])
def test_refusals_are_one_line(target, match):
    with pytest.raises(FitError) as exc:
        spec(target)
    msg = str(exc.value)
    assert match in msg and "\n" not in msg


def test_validation_cells_with_allow_validation():
    s = spec({"kind": "benchmark", "experiment": "kirsch1994", "cells": [[1.6, 15, 5.0]],
              "allow_validation": True})
    assert s.targets[0].n_points == 2


def test_residuals_agree_with_the_benchmark():
    """The fit target's log(K/K_data) at the preset is the benchmark's K_over_data."""
    s = spec({"kind": "benchmark", "experiment": "kirsch1994", "cells": [[0.8, 35, 5.0]]})
    R = Objective(s).residuals_chunk(np.atleast_2d(s.start_internal))[0]
    ratio = np.exp(R / np.sqrt(1 / 2))  # residual = sqrt(weight / m) log(ratio)
    cell = [c for c in kirsch.run(resolve_model("skeletal_fast_2state"), quick=True)["cells"]
            if (c["amplitude_mm"], c["bandwidth_hz"]) == (0.8, 35.0)][0]
    assert ratio[0] == pytest.approx(cell["K_over_data"], rel=0.03)
    assert ratio[1] == pytest.approx(cell["B_over_data"], rel=0.05)
