"""Unit tests of the calibration model (ar_markers_correction.core.calibration_model) and its
fitters (ar_markers_correction.calibration.fit), no ROS."""

import os

import numpy as np
import pytest
import yaml

from ar_markers_correction.calibration.fit import (calibration_residuals, fit_calibration,
                                                   fit_poly2, fit_poly23, mirror_right_to_left)
from ar_markers_correction.calibration.measurement_files import (MeasurementRow,
                                                                 read_calibration_table)
from ar_markers_correction.core.calibration_model import (CalibrationModel, THESIS_POLY_X, poly2,
                                                          poly23, poly23_terms)

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, 'data')
CONFIG = os.path.join(HERE, '..', 'config', 'calibration_thesis.yaml')

# Thesis Figure 9.7: the raw and the corrected point, printed by the thesis' own corrector.
RAW = (0.07983572036027908, -0.019748251885175705, 3.1474907398223877)
CORRECTED = (0.08223086916809581, -0.019748251885175705, 2.9944629432260492)


def sig4(v):
    """A number rounded to 4 significant digits."""
    return float('%.4g' % v)


@pytest.fixture
def table():
    return read_calibration_table(os.path.join(DATA, 'fig9_17.tsv'))


@pytest.fixture
def fig9_22():
    with open(os.path.join(DATA, 'fig9_22.yaml')) as f:
        return yaml.safe_load(f)


# -- polynomials -------------------------------------------------------------

def test_poly23_term_order_matches_design_matrix():
    rng = np.random.default_rng(1)
    p = rng.normal(size=9)
    x, y = rng.normal(size=50), rng.normal(size=50)
    np.testing.assert_allclose(poly23(p, x, y), poly23_terms(x, y) @ p, rtol=1e-13, atol=1e-13)
    # one coefficient at a time: the term of the module docstring
    terms = [lambda x, y: 1.0, lambda x, y: x, lambda x, y: y, lambda x, y: x ** 2,
             lambda x, y: x * y, lambda x, y: y ** 2, lambda x, y: x ** 2 * y,
             lambda x, y: x * y ** 2, lambda x, y: y ** 3]
    for i, term in enumerate(terms):
        e = np.zeros(9)
        e[i] = 1.0
        assert poly23(e, 1.7, -2.3) == pytest.approx(term(1.7, -2.3), rel=1e-14)


def test_poly2_is_highest_power_first():
    assert poly2([2.0, 3.0, 5.0], 10.0) == 235.0
    np.testing.assert_array_equal(poly2([1.0, 0.0, 0.0], [1.0, 2.0, 3.0]), [1.0, 4.0, 9.0])


# -- the thesis model --------------------------------------------------------

def test_figure_9_7_regression_vector_exact():
    model = CalibrationModel.thesis_default()
    assert model.correct(*RAW) == CORRECTED


def test_figure_9_7_regression_vector_vectorised():
    model = CalibrationModel.thesis_default()
    xs = np.array([RAW[0], 1.0])
    zs = np.array([RAW[2], 2.0])
    cx, cy, cz = model.correct(xs, np.array([RAW[1], 0.0]), zs)
    assert abs(cx[0] - CORRECTED[0]) <= 1e-15
    assert abs(cz[0] - CORRECTED[2]) <= 1e-15
    assert cy[0] == CORRECTED[1]


def test_thesis_listing_bug_is_not_reproduced():
    # The listing calls poly23(polyX, x, x): that does not give the printed x.
    assert poly23(THESIS_POLY_X, RAW[0], RAW[0]) != pytest.approx(CORRECTED[0], abs=1e-3)


def test_config_file_is_the_thesis_model():
    assert CalibrationModel.from_yaml(CONFIG) == CalibrationModel.thesis_default()


def test_deviation_model_and_floor():
    model = CalibrationModel.thesis_default()
    sx, sy, sz = model.deviation(1.0, 2.0)
    assert sx == pytest.approx(-0.0016 + 0.00828)
    assert sy == 0.01
    assert sz == pytest.approx(0.0009857 * 4 + 0.006637 * 2)
    # symmetric in the sign of x', z'
    assert model.deviation(-1.0, -2.0) == (sx, sy, sz)
    # 0 at the origin and negative past |x'| = 5.175 m: clamped to the floor
    assert model.deviation(0.0, 0.0) == (0.001, 0.01, 0.001)
    assert model.deviation(6.0, 1.0)[0] == 0.001
    arr = model.deviation(np.array([0.0, 1.0, 6.0]), np.array([1.0, 2.0, 3.0]))
    np.testing.assert_allclose(arr[0], [0.001, sx, 0.001])
    np.testing.assert_array_equal(arr[1], [0.01, 0.01, 0.01])
    assert np.all(arr[2] > 0.001)
    # one marker's floats: Python floats out, a nan stays nan (as np.maximum), = the arrays'
    one = model.deviation(6.0, float('nan'))
    assert [type(v) for v in one] == [float] * 3 and one[0] == 0.001 and one[2] != one[2]
    for xc, zc in ((0.3, 1.7), (4.9, 0.2), (-2.0, 5.5)):
        np.testing.assert_allclose(model.deviation(xc, zc), [v[0] for v in model.deviation(
            np.array([xc]), np.array([zc]))], rtol=1e-15)


def test_identity_model_does_not_correct():
    model = CalibrationModel.identity()
    assert model.correct(*RAW) == RAW
    # same uncertainties as the thesis model
    thesis = CalibrationModel.thesis_default()
    assert model.deviation(1.0, 2.0) == thesis.deviation(1.0, 2.0)


# -- fitting -----------------------------------------------------------------

def test_fig9_22_free_fit_gives_the_thesis_constants(fig9_22):
    for axis in ('x', 'z'):
        p = fit_poly2(fig9_22[axis]['position'], fig9_22[axis]['stdev'])
        assert [sig4(c) for c in p] == [sig4(c) for c in fig9_22[axis]['fitted']], axis
    px = fit_poly2(fig9_22['x']['position'], fig9_22['x']['stdev'])
    pz = fit_poly2(fig9_22['z']['position'], fig9_22['z']['stdev'])
    assert sig4(px[2]) == -1e-05
    assert sig4(pz[2]) == -0.0001086


def test_fig9_22_forced_fit_gives_the_thesis_coefficients(fig9_22):
    thesis = CalibrationModel.thesis_default()
    for axis, expected in (('x', thesis.polyX_dev), ('z', thesis.polyZ_dev)):
        p = fit_poly2(fig9_22[axis]['position'], fig9_22[axis]['stdev'],
                      force_zero_constant=True)
        assert p[2] == 0.0
        assert [sig4(c) for c in p[:2]] == [sig4(c) for c in expected[:2]], axis


def test_fig9_22_printed_table_does_not_give_the_thesis_coefficients(fig9_22):
    # The table prints 0.029 at 3 m; the coefficients were fitted with 0.028.
    p = fit_poly2(fig9_22['z']['position'], fig9_22['z']['stdev_printed_table'])
    assert sig4(p[0]) != 0.0009857


def test_fit_poly2_through_origin_is_the_constrained_optimum(fig9_22):
    v = np.asarray(fig9_22['z']['position'])
    s = np.asarray(fig9_22['z']['stdev'])
    p = fit_poly2(v, s, through_origin=True)
    assert p[2] == 0.0

    def sse(q):
        return np.sum((poly2(q, v) - s) ** 2)

    for d in ([1e-5, 0, 0], [-1e-5, 0, 0], [0, 1e-5, 0], [0, -1e-5, 0]):
        assert sse(p) < sse(p + np.array(d))
    # and never worse than zeroing the free fit's constant
    assert sse(p) <= sse(fit_poly2(v, s, force_zero_constant=True))


def test_fit_poly23_recovers_a_known_surface():
    rng = np.random.default_rng(7)
    p_true = rng.normal(scale=0.1, size=9)
    x, z = rng.uniform(-2, 2, 60), rng.uniform(0.5, 4.5, 60)
    np.testing.assert_allclose(fit_poly23(x, z, poly23(p_true, x, z)), p_true, atol=1e-10)


def test_fit_poly23_refuses_degenerate_data():
    with pytest.raises(ValueError, match='at least 9'):
        fit_poly23([0, 1], [1, 2], [0, 1])
    x = np.linspace(-1, 1, 20)
    with pytest.raises(ValueError, match='rank'):
        fit_poly23(x, np.full(20, 2.0), x)  # a single z: y-terms not determined
    with pytest.raises(ValueError, match='NaN'):
        fit_poly23(np.r_[x[:-1], np.nan], x + 2, x)


def test_fig9_17_raw_and_thesis_residuals(table):
    stats = calibration_residuals(CalibrationModel.thesis_default(), table)
    assert stats.n_rows == 28
    assert stats.rms_before_x == pytest.approx(0.071, abs=0.0005)
    assert stats.rms_before_z == pytest.approx(0.204, abs=0.0005)
    assert stats.rms_after_x == pytest.approx(0.024, abs=0.0005)
    assert stats.rms_after_z == pytest.approx(0.028, abs=0.0005)


def test_fig9_17_refit_is_no_worse_than_spec(table):
    model, stats = fit_calibration(table)
    # SPEC: RMS 0.018 m in x, 0.023 m in z (two significant digits)
    assert stats.rms_after_x < 0.0185
    assert stats.rms_after_z < 0.0235
    thesis = calibration_residuals(CalibrationModel.thesis_default(), table)
    assert stats.rms_after_x < thesis.rms_after_x
    assert stats.rms_after_z < thesis.rms_after_z
    assert stats.rms_before_x == thesis.rms_before_x
    # the statistics are those of the returned model
    assert calibration_residuals(model, table) == stats
    # and the uncertainty part comes from the base model
    assert model.polyX_dev == CalibrationModel.thesis_default().polyX_dev


def test_mirror_reproduces_the_fig9_17_table(table):
    right = table[table[:, 0] >= 0]
    assert len(right) == 16
    mirrored = mirror_right_to_left(right)
    assert mirrored.shape == table.shape

    def key(a):
        return a[np.lexsort((a[:, 1], a[:, 0]))]

    # same rows (the thesis printed the mirrored half with fewer digits)
    np.testing.assert_allclose(key(mirrored), key(table), atol=1e-7)
    # fitting the right half with mirror=True == fitting the mirrored table
    m1, s1 = fit_calibration(right, mirror=True)
    m2, s2 = fit_calibration(mirrored)
    assert m1.polyX == m2.polyX and m1.polyZ == m2.polyZ


def test_mirror_keeps_measurement_rows_and_refuses_left_rows():
    rows = [MeasurementRow(0.0, 1.0, -0.01, 0.001, 1.02, 0.002),
            MeasurementRow(1.2, 2.0, 1.26, 0.0025, 2.13, 0.0044)]
    out = mirror_right_to_left(rows)
    assert out == [MeasurementRow(-1.2, 2.0, -1.26, 0.0025, 2.13, 0.0044)] + rows
    with pytest.raises(ValueError, match='x_real < 0'):
        mirror_right_to_left(out)


# -- YAML --------------------------------------------------------------------

def test_yaml_round_trip_is_exact(tmp_path, table):
    model, _ = fit_calibration(table)
    path = tmp_path / 'calib.yaml'
    model.to_yaml(str(path))
    back = CalibrationModel.from_yaml(str(path))
    assert back == model
    assert back.polyZ == model.polyZ  # bit for bit
    assert CalibrationModel.from_yaml(model.to_dict()) == model


@pytest.mark.parametrize('change, message', [
    ({'polyX': [1.0, 2.0]}, "'polyX': expected 9 coefficients, got 2"),
    ({'polyZ_dev': [1.0, 2.0, 3.0, 4.0]}, "'polyZ_dev': expected 3 coefficients, got 4"),
    ({'polyZ': 'fast'}, "'polyZ': expected a list of 9 numbers"),
    ({'polyX_dev': [1.0, 'a', 0.0]}, r"'polyX_dev'\[1\]: expected a number"),
    ({'polyX_dev': [1.0, float('nan'), 0.0]}, r"'polyX_dev'\[1\]: not finite"),
    ({'sigma_y': -0.01}, "'sigma_y'"),
    ({'sigma_floor': 'x'}, "'sigma_floor'"),
    ({'polyx': [0.0] * 9}, 'unknown key.*polyx'),
])
def test_bad_yaml_is_named(tmp_path, change, message):
    data = CalibrationModel.thesis_default().to_dict()
    data.update(change)
    path = tmp_path / 'bad.yaml'
    with open(str(path), 'w') as f:
        yaml.safe_dump(dict(data), f)
    with pytest.raises(ValueError, match=message):
        CalibrationModel.from_yaml(str(path))


def test_missing_key_and_broken_yaml(tmp_path):
    data = dict(CalibrationModel.thesis_default().to_dict())
    del data['polyZ']
    with pytest.raises(ValueError, match='missing key.*polyZ'):
        CalibrationModel.from_yaml(data)
    path = tmp_path / 'broken.yaml'
    path.write_text('polyX: [1, 2\n')
    with pytest.raises(ValueError, match='broken.yaml: not valid YAML'):
        CalibrationModel.from_yaml(str(path))
    path.write_text('- 1\n- 2\n')
    with pytest.raises(ValueError, match='broken.yaml: .*expected a mapping'):
        CalibrationModel.from_yaml(str(path))


def test_unknown_keys_can_be_ignored():
    data = dict(CalibrationModel.thesis_default().to_dict(), max_range_z=4.5)
    with pytest.raises(ValueError, match='max_range_z'):
        CalibrationModel.from_yaml(data)
    assert CalibrationModel.from_yaml(data, ignore_unknown=True) == \
        CalibrationModel.thesis_default()
