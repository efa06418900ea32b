"""Which optional extra provides which heavy import, so a command that needs one says so in one line.

The base install runs the three processes and the ground station's flight commands
(pyproject.toml, ``dependencies``); the rest lives in extras, imported where it is used:

* ``plots``: matplotlib (figures of ``analyze --plot``, ``demo``, ``paper``, campaign reports);
* ``campaign``: Dask, pyarrow, scipy, statsmodels, SALib (campaigns: sampling, statistics, Parquet,
  the cluster);
* ``tune``: the campaign's and Optuna, cmaes (``tune``: the search, its SQLite study);
* ``filterpy``: filterpy (the reference Kalman backend; the vehicle runs its equations in scalar form);
* ``identify``: scipy, statsmodels, filterpy (``identify``: the fits, their statistics, the smoother);
* ``test``: all of them and the test tools.
"""

from __future__ import annotations

import importlib.util

EXTRA_OF_MODULE: dict[str, str] = {
    "matplotlib": "plots",
    "dask": "campaign",
    "distributed": "campaign",
    "pyarrow": "campaign",
    "scipy": "campaign",
    "statsmodels": "campaign",
    "filterpy": "filterpy",
    "SALib": "campaign",
    "optuna": "tune",
    "cmaes": "tune",
}
"""Top-level module name -> the extra that installs it."""


COMMAND_EXTRAS: dict[str, tuple[str, frozenset[str]]] = {
    "identify": ("identify", frozenset({"scipy", "statsmodels", "filterpy"})),
    "tune": ("tune", frozenset({"dask", "distributed", "pyarrow", "scipy", "statsmodels", "SALib", "optuna",
                                "cmaes"})),
}
"""Commands whose own extra installs a module another extra also has: command -> (extra, modules)."""


def missing_extra(exc: ImportError, command: str | None = None) -> str | None:
    """The one-line explanation of ``exc`` if an extra would fix it (None: not an extra's module);
    ``command``: the ground command that failed, whose own extra is named first."""
    name = (getattr(exc, "name", None) or "").split(".", 1)[0]
    extra = EXTRA_OF_MODULE.get(name)
    own = COMMAND_EXTRAS.get(command or "")
    if own is not None and name in own[1]:
        extra = own[0]
    if extra is None:
        return None
    return f"needs the '{extra}' extra ({name} is not installed): pip install 'depthpilot[{extra}]'"


def require(*modules: str) -> None:
    """Raise :class:`ModuleNotFoundError` for the first of ``modules`` that is not installed, so a
    command checks its extras before it starts work (the demo before it flies, not at its plot)."""
    for module in modules:
        if importlib.util.find_spec(module) is None:
            raise ModuleNotFoundError(f"No module named {module!r}", name=module)
