"""Physics world: 15-body PD humanoid in MuJoCo, carry/sit/climb scenes, batched env, episode records."""
