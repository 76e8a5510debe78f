"""Rigid-body dynamics of the airborne skateboard, written once in CasADi.

Modules:
    board        board geometry, mass, inertia and presets
    experiment   the experiment file (TOML) as frozen dataclasses
    rotations    quaternion / Euler-angle helpers (numpy)
    effects      the library of candidate effects (spec section 5)
    layout       named slices of flat vectors (decision variables, parameters, kernel inputs)
    state        a model's state layout and its attitude form (quaternion or Euler angles)
    model        the symbolic CasADi models "rigid" and "paper"
    integrators  fixed-step RK4 on a split grid, mapaccum / map batching
    simulate     simulate an experiment to a trajectory
"""
