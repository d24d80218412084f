"""EvoLogics S2C acoustic modems: the AT grammar (:mod:`.at`, pure, shared with the SITL's
emulator) and the asyncio driver. Importing this package imports neither asyncio code nor
a transport library."""
