"""filterpy's ``kalman`` and ``stats`` packages, imported lazily in the daemon's process.

The follower's filters use filterpy's ``KalmanFilter`` and ``Q_continuous_white_noise``
only (``medusa_onboard.estimation``). ``import filterpy.kalman`` runs that package's
``__init__``, which imports every filter of the library (UKF, EnKF, IMM, ...); its
``kalman_filter`` module imports ``filterpy.stats``, whose ``__init__`` imports
``scipy.stats`` and ``scipy.sparse``, and ``KalmanFilter`` calls ``filterpy.stats.logpdf``
only in its ``log_likelihood`` and ``likelihood`` properties. Together: 49 MB of peak
resident memory (a process that builds one range filter: 119 MB, 70 MB with
:func:`install`) and a second of start-up that the daemon never uses. ``scipy.linalg``
stays: ``filterpy.common`` imports it and ``Q_continuous_white_noise`` calls its
``block_diag`` at every prediction.

:func:`install` puts both packages, and ``filterpy`` itself (whose ``__init__`` imports
every subpackage), into ``sys.modules`` as the real packages (their own ``__path__``,
``__file__`` and ``__spec__``) without running their ``__init__``: a submodule
(``filterpy.kalman.kalman_filter``) imports as usual, ``KalmanFilter`` is that module's
class itself, and any other name of the package runs the real ``__init__`` into it first,
so code asking for ``filterpy.kalman.UnscentedKalmanFilter`` gets what it always got.
``filterpy.stats.logpdf`` is a function that imports the real one when first called. The
numbers the filters compute are the same (same code, same class).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from types import ModuleType
from typing import Any

ROOT = "filterpy"
KALMAN = "filterpy.kalman"
STATS = "filterpy.stats"

# what the daemon's filters import from each package, and the submodule that defines it
_LIGHT = {ROOT: {}, KALMAN: {"KalmanFilter": "kalman_filter"}, STATS: {}}


def _load_all(module: ModuleType) -> None:
    """Run the package's real ``__init__`` into ``module`` (once)."""
    if module.__dict__.get("_lazy_loaded"):
        return
    module._lazy_loaded = True  # before: its own imports may ask for its names
    spec = module.__spec__
    assert spec is not None and spec.loader is not None
    spec.loader.exec_module(module)


def _lazy_package(name: str) -> ModuleType:
    """The package ``name`` with its ``__init__`` not run (see the module docstring); its
    parent package must be in ``sys.modules`` already."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None or spec.submodule_search_locations is None:
        raise ImportError(f"no package {name}")
    module = importlib.util.module_from_spec(spec)
    light = _LIGHT[name]

    def __getattr__(attr: str) -> Any:
        if attr in light:
            value = getattr(importlib.import_module(f"{name}.{light[attr]}"), attr)
        elif attr == "logpdf" and name == STATS:
            value = _deferred_logpdf
        elif not attr.startswith("_") and importlib.util.find_spec(f"{name}.{attr}"):
            value = importlib.import_module(f"{name}.{attr}")  # a subpackage or submodule
        else:
            if not attr.startswith("__") or attr == "__all__":  # `import *` asks for __all__
                _load_all(module)
                if attr in module.__dict__:
                    return module.__dict__[attr]
            raise AttributeError(f"module {name!r} has no attribute {attr!r}")
        setattr(module, attr, value)
        return value

    module.__getattr__ = __getattr__  # type: ignore[method-assign]  (PEP 562)
    return module


def _deferred_logpdf(*args: Any, **kwargs: Any) -> Any:
    """``filterpy.stats.logpdf``, imported (with scipy.stats) at its first call."""
    from filterpy.stats.stats import logpdf

    return logpdf(*args, **kwargs)


def install() -> bool:
    """Make ``filterpy``, ``filterpy.kalman`` and ``filterpy.stats`` lazy in this process;
    False (nothing done) when one is imported already or filterpy is not installed."""
    names = (ROOT, KALMAN, STATS)
    if any(n in sys.modules for n in names):
        return False
    try:
        for name in names:  # parents first: find_spec of a child reads its parent's __path__
            module = _lazy_package(name)
            sys.modules[name] = module
            if "." in name:
                setattr(sys.modules[ROOT], name.rsplit(".", 1)[1], module)
    except ImportError:
        for name in names:
            sys.modules.pop(name, None)
        return False
    return True
