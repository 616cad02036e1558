"""The physics of the twin, as plain functions and arrays (no integration here).

- :mod:`.params`: a validated config turned into flat float arrays for the kernels.
- :mod:`.pump`: travel, pressure and the grasp command's travel goal.
- :mod:`.stiffness`: the restoring curve f(theta) and the finger stiffness.
- :mod:`.uncertainty`: the speed-to-spread table and seeded Monte Carlo draws.
- :mod:`.softening`: the Mullins-effect stiffness factor s(N).
- :mod:`.transfer`: the transfer function (paper eq. 7) and closed-form steady states.
"""
