"""``[robot] backend = "doosan"``: a Doosan A0509; ``robot`` drives it, ``config`` its keys."""
