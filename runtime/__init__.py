"""The runtime of a loop: perception (capture, tracker, smoother), the run log, fault injection."""
