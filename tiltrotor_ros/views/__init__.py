"""Views of a flight: the MuJoCo scene of a recorded state (scene), a snapshot from the bag (snapshot), video."""
