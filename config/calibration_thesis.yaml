# Camera calibration of the thesis (Intel RealSense D435i colour stream), read by
# ar_markers_correction.core.calibration_model.CalibrationModel.from_yaml and the corrector node.
# Frame: camera optical frame (x right, y down, z forward); all lengths in metres.
#
# Bias correction, measured (x, z) in -> true value out (thesis Figures 9.20 and 9.21,
# MATLAB fit(..., 'poly23')):
#   poly23(p, x, z) = p0 + p1*x + p2*z + p3*x^2 + p4*x*z + p5*z^2 + p6*x^2*z + p7*x*z^2 + p8*z^3
#   x' = poly23(polyX, x, z)    y' = y    z' = poly23(polyZ, x, z)
# Standard deviation at the corrected position (thesis Figures 9.23 and 9.24, 'poly2'):
#   poly2(p, v) = p0*v^2 + p1*v + p2
#   sigma_x = max(poly2(polyX_dev, |x'|), sigma_floor)
#   sigma_z = max(poly2(polyZ_dev, |z'|), sigma_floor)
#   sigma_y = sigma_y
# The fitted constant terms (-1e-05 and -0.0001086) were forced to 0 by the thesis.

description: Thesis Figures 9.20-9.24 (poly23 bias correction, poly2 std devs with the constants forced to 0).

# poly23 coefficients p00 p10 p01 p20 p11 p02 p21 p12 p03 giving the true x (m)
polyX: [-0.01141, 1.036, 0.01859, 0.003187, -0.04202, -0.00806, -0.00182, 0.00473, 0.001254]
# poly23 coefficients p00 p10 p01 p20 p11 p02 p21 p12 p03 giving the true z (m)
polyZ: [0.01062, 0.0008652, 0.9775, -0.007451, -0.0006507, -0.01042, -0.003513, 0.0001064, 0.0003376]

# poly2 coefficients [p0 (1/m), p1 (1), p2 (m)]: sigma_x (m) from |x'| (m).
# Turns negative past |x'| = 5.175 m: sigma_floor applies.
polyX_dev: [-0.0016, 0.00828, 0.0]
# poly2 coefficients [p0 (1/m), p1 (1), p2 (m)]: sigma_z (m) from |z'| (m)
polyZ_dev: [0.0009857, 0.006637, 0.0]

# standard deviation of y (m), a constant; unused by the 2-D EKF (y is vertical)
sigma_y: 0.01
# lowest sigma_x / sigma_z (m) ever reported (the curves are 0 at 0 and sigma_x < 0 far out)
sigma_floor: 0.001
