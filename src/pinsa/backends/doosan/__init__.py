"""``[robot] backend = "doosan"``: a Doosan A0509 on doosan-robot2 through rosbridge (``robot``)."""
