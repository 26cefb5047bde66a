"""pinsa: robotic Pinsa dough flattening after Colombo et al.: the loop and its workbench."""

__version__ = "0.1.0"
