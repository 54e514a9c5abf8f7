"""Plants: the kinematic plant with virtual springs, the MuJoCo plant, scenarios."""
