"""Figures of the twin, one layer above the engine; every function returns the figure.

- :mod:`.style`: the look shared by every figure (speed labels, finger colours, legends).
- :mod:`.runs`: new figures and axes, a run's figure, saving as PNG.
- :mod:`.paper`: the figures of :func:`softtwin.reproduce.reproduce` (the paper's Figs. 3-5).
- :mod:`.grasp`: grasp success against speed, a grasp in the plane and its traces.
- :mod:`.sweep`: sweep results against one or two varied parameters.
- :mod:`.sysid`: the figures of the identification report.
- :mod:`.drawing`: the environments' drawing of the fingers and the GIF writer.

Matplotlib is imported only when a figure is made; library code never calls ``plt.show()``.
"""

__all__: list[str] = []
