# turtlebotEKF.py overrides for the simulated worlds (scripts/demo, launch/simulation.launch):
# the simulated camera's error is exactly the corrector's model (no calibration residual), so
# the floor on a marker's σ only keeps R regular. On the robot keep config/ekf.yaml's 0.02 m,
# which covers the ~2 cm the thesis' correction surfaces leave on the real camera (SPEC).
measurement_sigma_floor: 0.005
