"""Campaigns of many in-process runs: ``medusa-sitl sweep``.

``grid`` (the ``--set KEY=V1,V2`` parameters, their cartesian product with the seeds, the
stable run ids; standard library only, so the command checks its flags before importing
anything heavy), ``jobs`` (one run as a picklable job: simulated, judged and turned into the
files of its run folder, in whatever process runs it), ``engines`` (where the jobs run: this
process, a local process pool, a Dask cluster), ``sweep`` (the campaign: validation, resume,
run folders, progress), ``report`` (``runs.csv`` and ``summary.md``) and ``plots`` (metric
against parameter; matplotlib is imported only there).

Imports: the in-process shell ``sitl.simulate``, ``sitl.results``, ``sitl.mission`` and
below; never the CLI or the multi-process shell.
"""
