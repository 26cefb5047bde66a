"""``[camera] backend = "kinect"``: an Azure Kinect; ``camera`` opens it, ``config`` its keys."""
