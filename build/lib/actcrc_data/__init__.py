"""The shipped configs as package data (installed as ``actcrc_data``): plants/, experiments.toml,
sweeps/, tuning/. Found by :func:`codegen.config.data_dir`."""
