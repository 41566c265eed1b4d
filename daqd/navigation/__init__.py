"""Navigation with a skill repertoire (paper §V-D): Reset-free Trial-and-Error.

``maze`` (maps, collision geometry, grid shortest path), ``gp`` (repertoire
GP), ``mcts`` (the planner), ``rte`` (the reset-free loop in the simulator).
"""
