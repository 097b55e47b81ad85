"""From a robot's logs to its plant file's numbers: logs read and written (`logs`),
the least-squares fit of what the logs make identifiable (`fit`)."""
