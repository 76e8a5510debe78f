"""IMU recordings of a flip: loading and validation, rest calibration, flight events,
a synthetic MPU6050 recorder, and attitude estimators that survive a kickflip.

Modules: `sensing.recording`, `sensing.rest`, `sensing.events`, `kickflip.testing.recorder`,
`sensing.data` (the lab flips shipped with the package), `sensing.filters`.
"""
