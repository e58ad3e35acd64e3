"""Input-output decoupling control of a free-floating satellite with a 3R arm, on Drake."""
