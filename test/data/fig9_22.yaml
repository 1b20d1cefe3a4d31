# Thesis Figure 9.22 ("Dades finals d'incertesa"): standard deviation of 100 readings of a
# marker at several distances, metres. Fitted with MATLAB fit(..., 'poly2') in §9.7.2.
# z at 3 m: the MATLAB script used 0.028 (which reproduces the printed coefficients);
# the printed table says 0.029 (kept as stdev_printed_table).
x:
  position: [0.0, 0.5, 1.0, 1.5]          # |x| (m)
  stdev: [0.0, 0.0037, 0.0067, 0.0088]    # m
  # thesis Figure 9.23: p1 p2 p3 of p1*v^2 + p2*v + p3 (free fit; p3 later forced to 0)
  fitted: [-0.0016, 0.00828, -1.0e-05]
z:
  position: [0.0, 1.0, 2.0, 3.0, 4.0]          # z (m)
  stdev: [0.0, 0.007, 0.018, 0.028, 0.0424]    # m, as in the MATLAB script
  stdev_printed_table: [0.0, 0.007, 0.018, 0.029, 0.0424]
  # thesis Figure 9.24 (free fit; p3 later forced to 0)
  fitted: [0.0009857, 0.006637, -0.0001086]
