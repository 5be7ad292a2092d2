"""Which platform decides the last bits of the model's floats (ROS-free).

The model's arithmetic is fixed by the code, but the last bits of a result are not: numpy
picks a SIMD implementation of ``exp`` and of its sums at run time from the processor's
features, and numba compiles the kernels for the host processor (LLVM's CPU name and
features). Two machines with the same code can therefore differ by a few units in the last
place, and the slack root finder and threshold decisions can let such differences grow to
about 1e-8 of an output over a long run. A recording stores the fingerprint of the platform
that made it (:func:`platform_fingerprint`); a replay on an equal fingerprint must be
bit-identical, one on another (or an unknown) platform is compared within a tolerance
(:mod:`xbridge_ros.replay`, docs/muscle_node.md "Replay and verify").

The fingerprint holds only what decides floating-point results: processor architecture and
features as numpy and (for the numba backend) LLVM see them, and the versions of Python,
numpy, numba and llvmlite. Host names and paths are not in it.
"""

from __future__ import annotations

import json
import platform
import sys
from collections.abc import Mapping
from typing import Any

#: Metadata key under which a recording stores :func:`platform_fingerprint` as JSON.
PLATFORM_KEY = "platform_json"


def _numpy_part() -> dict[str, Any]:
    import numpy as np
    try:
        from numpy._core import _multiarray_umath as umath
    except ImportError:  # numpy < 2
        from numpy.core import _multiarray_umath as umath  # type: ignore[no-redef]
    features = getattr(umath, "__cpu_features__", {})
    return {"numpy": np.__version__,
            "numpy_cpu_features": sorted(k for k, v in features.items() if v)}


def _numba_part() -> dict[str, Any]:
    try:
        import llvmlite
        import llvmlite.binding as llvm
        import numba
        from numba.core import config
    except ImportError:
        return {"numba": None}
    cpu = config.CPU_NAME or llvm.get_host_cpu_name()
    features = config.CPU_FEATURES
    if features is None:
        features = sorted(k for k, v in llvm.get_host_cpu_features().items() if v)
    return {"numba": numba.__version__, "llvmlite": llvmlite.__version__,
            "llvm_cpu": cpu, "llvm_cpu_features": features}


def platform_fingerprint(backend: str) -> dict[str, Any]:
    """What decides the last bits of a run on ``backend`` (``numpy`` or ``numba``) here.

    JSON-safe. The numba part is present only for the numba backend (a numpy run does not
    depend on numba's code generation)."""
    fp: dict[str, Any] = {
        "machine": platform.machine(),
        "system": platform.system(),
        "libc": "-".join(platform.libc_ver()),
        "python": "{}.{}.{}".format(*sys.version_info[:3]),
        "backend": backend,
    }
    fp |= _numpy_part()
    if backend == "numba":
        fp |= _numba_part()
    return fp


def fingerprint_json(backend: str) -> str:
    """:func:`platform_fingerprint` as canonical JSON (sorted keys)."""
    return json.dumps(platform_fingerprint(backend), sort_keys=True)


def parse_fingerprint(text: str | None) -> dict[str, Any] | None:
    """A stored fingerprint, or None where there is none or it does not parse."""
    if not text:
        return None
    try:
        data = json.loads(text)
    except ValueError:
        return None
    return data if isinstance(data, dict) else None


def differences(recorded: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """Names of the fingerprint fields that differ (missing on one side counts)."""
    return sorted(k for k in set(recorded) | set(current) if recorded.get(k) != current.get(k))


def describe_difference(recorded: Mapping[str, Any], current: Mapping[str, Any]) -> str:
    """A short phrase naming what differs, e.g. ``numpy 2.3.1 here 2.4.6; llvm_cpu ...``."""
    parts = []
    for key in differences(recorded, current):
        a, b = recorded.get(key), current.get(key)
        if isinstance(a, list) and isinstance(b, list):
            only_rec = sorted(set(a) - set(b))
            only_here = sorted(set(b) - set(a))
            bits = []
            if only_rec:
                bits.append("recorded with " + ",".join(only_rec[:4])
                            + ("..." if len(only_rec) > 4 else ""))
            if only_here:
                bits.append("here also " + ",".join(only_here[:4])
                            + ("..." if len(only_here) > 4 else ""))
            parts.append(f"{key}: {'; '.join(bits)}")
        else:
            parts.append(f"{key} {a} (here {b})")
    return "; ".join(parts)


def fingerprint_id(backend: str) -> str:
    """A short stable name of :func:`platform_fingerprint` (12 hex digits of its SHA-256),
    for tables of results that hold on one platform only."""
    import hashlib
    return hashlib.sha256(fingerprint_json(backend).encode()).hexdigest()[:12]
