"""``[camera] backend = "kinect"``: the Azure Kinect DK through pyk4a (``camera``)."""
