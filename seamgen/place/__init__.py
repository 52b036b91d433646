"""Cell set-up from a bare body: where the body goes in front of the robot (search), how
well the robot then reaches the seams (reach), the home pose (home), and the whole set-up
as one call (setup). docs/placement.md."""

from seamgen.place.home import choose_home, home_problem
from seamgen.place.reach import RATINGS, ReachMap, Requirements, reach_map
from seamgen.place.search import Box, Constraints, Placement, place
from seamgen.place.setup import BodySetup, place_body

__all__ = ["RATINGS", "BodySetup", "Box", "Constraints", "Placement", "ReachMap", "Requirements", "choose_home",
           "home_problem", "place", "place_body", "reach_map"]
