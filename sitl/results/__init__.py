"""What a run leaves behind: scores, tables, files and figures, shared by both shells.

``metrics`` (eps/delta from ground truth, the pass criteria), ``scoring`` (tables and the
one scoring function of a run), ``outputs`` (CSV and JSON files of a run folder),
``figures`` (the paper's figures; matplotlib is imported only here, only when drawing).

Imports: ``sitl.mission``, ``sitl.world`` and below; never a shell.
"""
