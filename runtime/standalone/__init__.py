"""The standalone C export: one controller variant as a C99 folder (no Python, no CasADi, no
heap) with its parameters, a header, an example loop and a CMake file.

Takes a prepared run (``simulation``); gives a folder that compiles and runs on its own.
"""
