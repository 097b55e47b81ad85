"""Desired paths as data: piecewise polynomials, their limits, waypoints and reference tables.

Takes waypoints, samples or derivatives at knots and a plant's ``[limits]``; gives a
`Trajectory` (derivatives 0 to 4 continuous, checked exactly against the limits) and the
flat table a library built with ``reference="table"`` reads. Imports only ``compiled``.
"""
