"""The compiled library and its contract: find, (re)build and load a plant's library.

Takes a plant config (``codegen.plant``) and gives a loaded `Library` (its meta data, the
variants' signatures, ctypes loops and CasADi functions), the rigid dynamics at a state
(`dynamics`) and measures of a run's arrays (`metrics`). First of runtime's stages.
"""
