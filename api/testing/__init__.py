"""Generators of synthetic recordings for the tests and benchmarks, with truth models of their own.

``hidden_truth``    an independent truth simulator (DOP853, effect forms the fitting model does not share)
``hidden_effects``  random hidden-effect cases: an effect, its size, the flick, the sample rate, the seed
``recorder``        an MPU6050 + FSR recorder: noise, bias, scale, cross-axis, jitter, lever arm, clipping
``synthetic``       seeded synthetic fit cases from the tool's own model (calibration coverage)

Not part of the runtime API: nothing under ``kickflip.dynamics``, ``kickflip.sensing`` or
``kickflip.planner`` imports it.
"""
