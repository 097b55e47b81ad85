"""Videos of runs: a saved or fresh `Run` rendered by MuJoCo's offscreen renderer to GIF or MP4.

Takes a `Run`; gives a video file. Imports ``results`` and ``simulation``.
"""
