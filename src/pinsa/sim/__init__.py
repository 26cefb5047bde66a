"""The simulated station: dough physics, the MuJoCo scene, a noisy depth camera, robot timing."""
