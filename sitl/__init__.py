"""Simulator of the formation: the sea, the vehicles and the shells that run the onboard cores.

Floors, top to bottom (imports only go down; ``lint-imports`` checks it):

- ``cli``: ``medusa-sitl`` (``simulate``, ``run``, ``sweep``);
- ``campaign/``: campaigns of many in-process runs (``sweep``): the grid, the engines (this
  process, a local pool, a Dask cluster), resume, ``runs.csv``, ``summary.md`` and plots;
- ``simulate`` (the in-process shell: every core stepped in one loop) and ``multiprocess/``
  (the world process and the real daemons), independent of each other;
- ``results/``: metrics, scoring, run-folder files and figures, shared by both shells;
- ``world``: the world of one mission (vehicles, sensors, channel, radio, ground truth);
- ``mission``: mission files (TOML, ``extends``, validation);
- ``physics/``: MEDUSA dynamics and the acoustic channel.

Everything here may import ``medusa_onboard`` (below the daemon); nothing there imports ``sitl``.
"""
