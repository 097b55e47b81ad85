"""From a robot's logs to its plant file's numbers.

Takes CSV logs of a robot's motion (`logs`: t, q_, q_m_, tau_, u_ per joint) and the plant file
of its model; gives the least-squares estimates of what the logs make identifiable, with their
standard errors, and a plant-file fragment (`fit`).
"""
