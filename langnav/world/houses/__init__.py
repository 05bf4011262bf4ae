"""Procedural houses: the built-in default world (rooms, floors, stairs, doors, objects)."""

from langnav.world.houses.house import House, HouseObject, generate_house
from langnav.world.houses.priors import Priors, load_priors

__all__ = ["House", "HouseObject", "Priors", "generate_house", "load_priors"]
