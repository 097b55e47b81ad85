"""A run: its spec and options, the prepared library and theta, the checks before it, the
compiled loop in every mode, the sensors and observer, the MuJoCo engine and why a loop stopped.

Takes a plant name and run options; gives a `Run` (``results``). Imports ``compiled``,
``paths`` and ``results``.
"""
