"""maglev_env: Gymnasium environments and diagnostics for the dynamic instability of EDS maglev vehicles.

Physics after Zhu, Cai, Chen et al., "Numerical Analysis for Dynamic Instability of Electrodynamic Maglev
Systems", Shock and Vibration 2(4):339-349 (1995).
"""

__version__ = "0.1.0"
