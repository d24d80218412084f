"""The bottom floor: small helpers every other floor may use.

``angles`` (wrapping, saturation, circular means), ``config`` (the pydantic base model, TOML
reading and errors that name file, key and reason), ``geo`` (local NED metres <-> WGS-84),
``clock`` (the monotonic and lockstep clocks of the shells).

Imports: the standard library, numpy and pydantic only; nothing else of this project.
"""
