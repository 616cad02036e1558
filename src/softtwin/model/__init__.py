"""The physics of the twin, as plain functions and arrays (no integration here).

- :mod:`.params`: a validated config turned into flat float arrays for the kernels, and the
  names of the packed parameter rows.
- :mod:`.command`: grasp commands and motor-speed profiles as the kernel's inputs.
- :mod:`.pump`: travel, pressure and the grasp command's travel goal.
- :mod:`.stiffness`: the restoring curve f(theta) and the finger stiffness.
- :mod:`.uncertainty`: the speed-to-spread table and seeded Monte Carlo draws.
- :mod:`.softening`: the Mullins-effect stiffness factor s(N).
- :mod:`.transfer`: the transfer function (paper eq. 7) and closed-form steady states.

The subpackage re-exports nothing: import from the module that holds a name.
"""

__all__: list[str] = []
