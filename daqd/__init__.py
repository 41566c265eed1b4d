"""daqd: Dynamics-Aware Quality-Diversity (Lim et al., ICRA 2022), reproducible."""

import os

# libgomp's default spin-waiting makes 2 torch threads up to 10x slower than one
# when another process holds a core (a simulator worker, another Snakemake job);
# passive waiting costs nothing on free cores. It must be set before torch is
# imported, hence here; a value the user set wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
