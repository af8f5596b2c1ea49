"""RideSafe solver: vehicle-track-bridge-subgrade dynamics under foundation settlement.

Pure numerics (NumPy/SciPy). Imports nothing from ``app`` or ``worker``.
SI units inside; names that leave the solver carry their unit.
Sign convention everywhere: displacements and settlements positive downward,
spring and fastener forces positive in compression.
"""

__version__ = "0.1.0"
