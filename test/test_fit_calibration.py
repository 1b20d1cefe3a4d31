"""Tests of the calibration fitter (ar_markers_correction.calibration.fit_report,
ar_markers_correction.tools.fit_calibration, scripts/fit_calibration) on the thesis' data:
Figure 9.17 (bias table) and Figure 9.22 (standard deviations)."""

import os
import subprocess

import numpy as np
import pytest

from ar_markers_correction.calibration.fit_report import (fit, fit_deviation, format_report,
                                                          load_measurements,
                                                          read_deviation_data)
from ar_markers_correction.calibration.measurement_files import (measurement_name,
                                                                 read_calibration_table,
                                                                 write_calibration_table,
                                                                 write_measurement_file)
from ar_markers_correction.core.calibration_model import (CalibrationModel, THESIS_POLY_X_DEV,
                                                          THESIS_POLY_Z_DEV, poly2)
from ar_markers_correction.tools.fit_calibration import main

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
TABLE = os.path.join(HERE, 'data', 'fig9_17.tsv')
FIG9_22 = os.path.join(HERE, 'data', 'fig9_22.yaml')
SYSTEM_PY = '/usr/bin/python3'


@pytest.fixture
def thesis_fit():
    return fit(load_measurements(table=TABLE), read_deviation_data(FIG9_22))


def test_thesis_data_reproduce_the_spec_numbers(thesis_fit):
    r = thesis_fit
    assert len(r.data) == 28
    # SPEC: least squares RMS 0.018 m (x) and 0.023 m (z); raw 0.071 m and 0.204 m; the
    # thesis' own coefficients 0.024 m and 0.028 m
    assert round(r.fitted['x'].rms, 3) == 0.018 and round(r.fitted['z'].rms, 3) == 0.023
    assert round(r.raw['x'].rms, 3) == 0.071 and round(r.raw['z'].rms, 3) == 0.204
    assert round(r.reference_residuals['x'].rms, 3) == 0.024
    assert round(r.reference_residuals['z'].rms, 3) == 0.028
    # largest errors: the raw table's (computed from the table directly), and ordering
    t = read_calibration_table(TABLE)
    assert r.raw['x'].max == pytest.approx(np.max(np.abs(t[:, 2] - t[:, 0])), abs=1e-12)
    assert r.raw['z'].max == pytest.approx(np.max(np.abs(t[:, 3] - t[:, 1])), abs=1e-12)
    assert r.fitted['x'].max < r.raw['x'].max and r.fitted['z'].max < r.raw['z'].max


def test_thesis_sigma_curves_are_reproduced(thesis_fit):
    # the "forced" fit (the thesis' way) gives its Figure 9.23 / 9.24 coefficients
    m = thesis_fit.model
    np.testing.assert_allclose(m.polyX_dev, THESIS_POLY_X_DEV, rtol=1e-4, atol=1e-12)
    np.testing.assert_allclose(m.polyZ_dev, THESIS_POLY_Z_DEV, rtol=1e-4, atol=1e-12)


def test_free_and_origin_deviation_fits(thesis_fit):
    d = read_deviation_data(FIG9_22)
    free = fit_deviation(d.x[0], d.x[1], 'free')
    assert float('%.2g' % free[2]) == -1e-05          # the constant the thesis printed
    free_z = fit_deviation(d.z[0], d.z[1], 'free')
    assert float('%.4g' % free_z[2]) == -0.0001086
    origin = fit_deviation(d.z[0], d.z[1], 'origin')
    assert origin[2] == 0.0
    e_origin = poly2(origin, d.z[0]) - d.z[1]
    e_forced = poly2(thesis_fit.model.polyZ_dev, d.z[0]) - d.z[1]
    assert np.sum(e_origin ** 2) <= np.sum(e_forced ** 2)   # the constrained optimum
    with pytest.raises(ValueError, match='expected one of'):
        fit_deviation(d.z[0], d.z[1], 'median')


def test_report_lists_residuals_coefficients_and_the_negative_sigma(thesis_fit):
    text = format_report(thesis_fit)
    for needle in ('raw measurement', '0.0714', '0.2044', 'reference (thesis)', '0.0239',
                   '0.0283', 'this fit', '0.0182', '0.0226', 'polyX = [', 'polyZ = [',
                   'sigma_x = [-0.0016, 0.00828, 0]', 'past |x| = 5.17 m'):
        assert needle in text, needle


def test_yaml_round_trips_through_the_corrector_loader(tmp_path, thesis_fit, capsys):
    out = str(tmp_path / 'calib.yaml')
    assert main(['--table', TABLE, '--deviation-data', FIG9_22, '--out', out]) == 0
    loaded = CalibrationModel.from_yaml(out)
    assert loaded == thesis_fit.model
    assert loaded.polyX == thesis_fit.model.polyX        # exact, not approximately
    assert 'RMS x 0.0182 m' in loaded.description
    assert 'wrote %s' % out in capsys.readouterr().out


def test_mirrored_right_half_gives_the_same_fit(tmp_path, thesis_fit):
    t = read_calibration_table(TABLE)
    right = str(tmp_path / 'right.tsv')
    write_calibration_table(right, t[t[:, 0] >= 0])
    r = fit(load_measurements(table=right, mirror=True), read_deviation_data(FIG9_22))
    assert len(r.data) == 28 and r.data.mirrored
    np.testing.assert_allclose(r.model.polyX, thesis_fit.model.polyX, atol=1e-6)
    np.testing.assert_allclose(r.model.polyZ, thesis_fit.model.polyZ, atol=1e-6)


def test_mirror_of_a_mirrored_table_is_refused(capsys):
    assert main(['--table', TABLE, '--mirror']) == 1
    assert 'drop --mirror' in capsys.readouterr().err


def test_table_without_deviation_data_keeps_the_base_curves(thesis_fit):
    r = fit(load_measurements(table=TABLE))
    assert r.deviation is None
    assert r.model.polyX_dev == CalibrationModel.thesis_default().polyX_dev
    assert r.model.polyX == thesis_fit.model.polyX
    assert 'curves kept from the base model' in format_report(r)


def _write_right_half_files(directory):
    """The right half of Figure 9.17 as measurement files, with standard deviations that
    follow the thesis' curves exactly (two readings mean -/+ d give stdev sqrt(2) d)."""
    t = read_calibration_table(TABLE)
    os.makedirs(directory)
    for rx, rz, mx, mz in t[t[:, 0] >= 0]:
        sx = poly2(THESIS_POLY_X_DEV, abs(rx))
        sz = poly2(THESIS_POLY_Z_DEV, rz)
        dx, dz = sx / np.sqrt(2.0), sz / np.sqrt(2.0)
        write_measurement_file(os.path.join(directory, measurement_name(rx, rz) + '.csv'),
                               rx, rz, [mx - dx, mx + dx], [mz - dz, mz + dz])


def test_directory_of_measurement_files(tmp_path, thesis_fit):
    d = str(tmp_path / 'meas')
    _write_right_half_files(d)
    r = fit(load_measurements(directory=d, mirror=True), deviation_mode='free')
    assert len(r.data) == 28
    np.testing.assert_allclose(r.model.polyX, thesis_fit.model.polyX, atol=1e-6)
    np.testing.assert_allclose(r.model.polyZ, thesis_fit.model.polyZ, atol=1e-6)
    # the stdev columns (each file once, before mirroring) give back the curves
    assert r.deviation.x[0].size == 16
    np.testing.assert_allclose(r.model.polyX_dev, THESIS_POLY_X_DEV, atol=1e-7)
    np.testing.assert_allclose(r.model.polyZ_dev, THESIS_POLY_Z_DEV, atol=1e-7)


def test_bad_inputs_are_named(tmp_path, capsys):
    assert main([str(tmp_path / 'missing')]) == 1
    assert 'not a directory' in capsys.readouterr().err
    os.makedirs(str(tmp_path / 'empty'))
    assert main([str(tmp_path / 'empty')]) == 1
    assert 'no measurement files' in capsys.readouterr().err
    bad = tmp_path / 'dev.yaml'
    bad.write_text('x: {position: [0, 1, 2]}\n')
    assert main(['--table', TABLE, '--deviation-data', str(bad)]) == 1
    assert 'x: {position' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([])                             # neither a directory nor --table


def test_plot_in_process(tmp_path, thesis_fit):
    pytest.importorskip('matplotlib')
    from ar_markers_correction.calibration.fit_report import plot_fit
    png = str(tmp_path / 'fit.png')
    plot_fit(thesis_fit, png)
    with open(png, 'rb') as f:
        assert f.read(8) == b'\x89PNG\r\n\x1a\n'


def test_cli_writes_yaml_and_plot(tmp_path):
    if not os.path.exists(SYSTEM_PY):
        pytest.skip('no %s' % SYSTEM_PY)
    has_mpl = subprocess.call([SYSTEM_PY, '-c', 'import matplotlib'],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) == 0
    out, png = str(tmp_path / 'calib.yaml'), str(tmp_path / 'calib.png')
    cmd = [SYSTEM_PY, os.path.join(ROOT, 'scripts', 'fit_calibration'), '--table', TABLE,
           '--deviation-data', FIG9_22, '--out', out] + (['--plot', png] if has_mpl else [])
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, 'src'), MPLBACKEND='Agg')
    p = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                       universal_newlines=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert '0.0182' in p.stdout and '0.0226' in p.stdout
    assert CalibrationModel.from_yaml(out).polyX_dev == pytest.approx(THESIS_POLY_X_DEV)
    if has_mpl:
        assert os.path.getsize(png) > 10000
