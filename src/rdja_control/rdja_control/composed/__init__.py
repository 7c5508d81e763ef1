"""The composed container: driver, estimator and controller of one mechanism in one process."""
