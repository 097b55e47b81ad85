"""The generator: a plant file in, a compiled library out, in five stages that import one way.

``plant`` (files -> a typed :class:`~codegen.plant.config.PlantConfig`, no SymPy) ->
``energy`` (an energy plant -> H, C, g, K, W_r in SymPy) -> ``spatial`` (a URDF arm -> the same
terms as recursive CasADi functions) -> ``derive`` (dynamics -> the controller programs of every
variant) -> ``emit`` (programs -> CasADi -> C -> a compiled, checksummed library).
``errors``, ``limits`` and ``processes`` are shared by every stage and by the runtime.
"""
