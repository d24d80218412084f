"""The exit codes of ``medusa-onboard`` (the table in :mod:`medusa_onboard.daemon.cli`).

One module below the command line, the daemon and its control loop, so that each of them
imports the codes without importing the others (no import circle; ``tests/test_layers.py``
keeps it so). Standard library only, nothing at all in fact: ``--help`` stays fast.
"""

EXIT_OK = 0
"""Stopped by SIGINT or SIGTERM, or the orchestrator that started it is gone (thrust
zeroed, logs flushed); ``--help``."""
EXIT_INTERNAL = 1
"""Internal error (10 failed control frames in a row)."""
EXIT_CONFIG = 2
"""Bad arguments or configuration: the message names the flag, or the file, key, reason."""
EXIT_LINK_START = 3
"""A link could not be opened at start (a UDP port in use, a device missing)."""
EXIT_LINK_LOST = 4
"""Link lost: in SITL no sensor frame from the world for ``link_timeout`` s of wall time."""
EXIT_DISK = 5
"""A log file could not be created or written at start (disk full, read-only folder): the
message names the file. The same number as ``medusa-sitl``'s code for a file it cannot
write (``sitl.results.outputs.EXIT_OUTPUT``): the SITL orchestrator reads a daemon's 5 so."""
