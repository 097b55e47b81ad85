"""The application on top of the pipeline: the ``actcrc`` command line (``python -m actcrc``).

Layers, each importing only those before it: ``codegen`` (model -> derivation -> C) <-
``runtime`` (compiled library -> simulation) <- ``studies``, ``bench`` <- ``actcrc``.
"""
