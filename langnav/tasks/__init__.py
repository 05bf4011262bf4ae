"""Navigation tasks built on the world graph: R2R-style instruction following and its evaluation."""
