"""Social-force crowd simulation, the paper's corridor scenarios and headless closed-loop runs."""
