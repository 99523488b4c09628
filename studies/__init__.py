"""Studies on top of the controller: the paper's experiments, Sec 4, sweeps and their runner,
the bench, the online-learning campaign, the neck study and video."""
