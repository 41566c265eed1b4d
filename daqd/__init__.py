"""daqd: Dynamics-Aware Quality-Diversity (Lim et al., ICRA 2022), reproducible."""

__version__ = "0.1.0"
