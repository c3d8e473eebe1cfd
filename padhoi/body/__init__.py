"""Body models: the SMPL-22 kinematic body and the 15-body physics humanoid skeleton."""
