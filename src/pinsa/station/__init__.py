"""Hardware seams: the Camera and Robot contracts, the safety envelope, and their registries."""
