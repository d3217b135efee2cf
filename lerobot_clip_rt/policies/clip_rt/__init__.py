"""CLIP-RT policy: configuration, model and processors, following LeRobot's layout."""
