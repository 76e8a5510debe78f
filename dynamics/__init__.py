"""Rigid-body dynamics of the airborne skateboard, written once in CasADi.

Modules:
    board        board geometry, mass, inertia and presets
    experiment   the experiment file (TOML) as frozen dataclasses
    rotations    quaternion / Euler-angle helpers (numpy)
    effect       what an effect is: its parameters and its terms (the Effect base class)
    effect_library  the library of candidate effects (spec section 5), one class each
    effects      the registry of effects and the layout of the shared parameter vector
    model        the symbolic CasADi models "rigid" and "paper"
    integrators  fixed-step RK4 on a split grid, mapaccum / map batching
    simulate     simulate an experiment to a trajectory
"""
