"""C1: the dual-layer semantic-spatial belief map (`sec:c1`); the map itself is in ``belief_map``."""
