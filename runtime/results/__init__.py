"""What a run leaves: the `Run` record (saved and loaded back), its figures and the staged
writing of result files.

Takes a finished run's arrays and meta data; gives its errors, estimates, plots and files.
Imports only ``compiled`` and ``paths``.
"""
