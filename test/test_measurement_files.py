"""Unit tests of the thesis' measurement files and calibration tables
(ar_markers_correction.calibration.measurement_files), no ROS."""

import csv
import io
import os

import numpy as np
import pytest

from ar_markers_correction.calibration.measurement_files import (MeasurementRow,
                                                                 measurement_name,
                                                                 parse_measurement_name,
                                                                 read_calibration_table,
                                                                 read_measurement_dir,
                                                                 read_measurement_file,
                                                                 write_calibration_table,
                                                                 write_measurement_file)

DATA = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data')


@pytest.fixture
def table():
    return read_calibration_table(os.path.join(DATA, 'fig9_17.tsv'))


@pytest.mark.parametrize('name, expected', [
    ('1-2_2', (1.2, 2.0)), ('-1-2_2', (-1.2, 2.0)), ('0-5_1', (0.5, 1.0)),
    ('-0-5_1-25', (-0.5, 1.25)), ('-1_3', (-1.0, 3.0)), ('0_4', (0.0, 4.0)),
    ('data/2-4_4.csv', (2.4, 4.0)), ('1.2_2.csv', (1.2, 2.0)),
])
def test_parse_measurement_name(name, expected):
    assert parse_measurement_name(name) == expected


@pytest.mark.parametrize('name', ['1-2', '1-2_2_3', '1--2_2', '-_2', '1-2-3_2', 'a_2', '1-2_'])
def test_parse_measurement_name_refuses(name):
    with pytest.raises(ValueError, match='measurement name'):
        parse_measurement_name(name)


@pytest.mark.parametrize('x, z', [(1.2, 2.0), (-1.2, 2.0), (0.0, 1.0), (-0.5, 1.25),
                                  (2.4, 4.0), (-0.000001, 3.0)])
def test_measurement_name_round_trip(x, z):
    assert parse_measurement_name(measurement_name(x, z)) == (x, z)


def test_measurement_name_format():
    assert measurement_name(1.2, 2) == '1-2_2'
    assert measurement_name(-1.2, 2) == '-1-2_2'
    assert measurement_name(-0.0, 0.5) == '0_0-5'


def test_measurement_file_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    xs = rng.normal(1.259745, 0.002552, 100)
    zs = rng.normal(2.133567, 0.004443, 100)
    path = tmp_path / (measurement_name(1.2, 2.0) + '.csv')
    row = write_measurement_file(str(path), 1.2, 2.0, xs, zs)
    assert row.x_stdev == pytest.approx(np.std(xs, ddof=1), rel=1e-15)
    text = path.read_text()
    rows = list(csv.reader(io.StringIO(text)))          # a real CSV, the header of the docs
    assert rows[0] == ['xReal', 'zReal', 'x_mean', 'x_stdev', 'z_mean', 'z_stdev']
    assert len(rows) == 2 and rows[1][:2] == ['1.2', '2']
    assert [float(v) for v in rows[1][2:]] == list(row[2:])
    assert read_measurement_file(str(path)) == row
    assert read_measurement_dir(str(tmp_path)) == [row]


def test_read_the_thesis_figure_9_15(tmp_path):
    path = tmp_path / '1-2_2.csv'
    path.write_text('xReal\tzReal\tx\t\tz\t\n\t\tmean\tstdev\tmean\tstdev\n'
                    '1.2\t2\t1.259745\t0.002552\t2.133567\t0.004443\n')
    assert read_measurement_file(str(path)) == \
        MeasurementRow(1.2, 2.0, 1.259745, 0.002552, 2.133567, 0.004443)


def test_bad_measurement_files(tmp_path):
    path = tmp_path / '1-2_2.csv'
    path.write_text('xReal\tzReal\tx\t\tz\t\n1.2\t2\t1.25\t0.002\n')
    with pytest.raises(ValueError, match='1-2_2.csv:2: expected 6 values'):
        read_measurement_file(str(path))
    path.write_text('xReal\tzReal\tx\t\tz\t\n')
    with pytest.raises(ValueError, match='exactly one measurement row, found 0'):
        read_measurement_file(str(path))
    path.write_text('1.3\t2\t1.25\t0.002\t2.1\t0.004\n')
    with pytest.raises(ValueError, match='name says'):
        read_measurement_dir(str(tmp_path))
    with pytest.raises(ValueError, match='at least 2 readings'):
        write_measurement_file(str(path), 1.2, 2.0, [1.0], [2.0, 2.1])


def test_calibration_table_round_trip(tmp_path, table):
    path = tmp_path / 'table.tsv'
    write_calibration_table(str(path), table)
    np.testing.assert_array_equal(read_calibration_table(str(path)), table)
