"""Model files: the F-16 default, ROS typing rules and errors that name the key."""

import re
import textwrap

import numpy as np
import pytest
from truth import references

from pc_robust_ros.params import (
    ConfigError,
    default_params_file,
    load_model,
    model_from_parameters,
    parameters_of,
    read_parameters,
)


def test_f16_model(f16):
    assert f16.states == ('V', 'alpha', 'q', 'theta', 'T')
    assert f16.inputs == ('delta_e', 'delta_th')
    assert f16.names == ('d',) and f16.densities[0].spec() == 'uniform(-1, 1)'
    A, B = f16.matrices(np.array([[-1.0], [0.0], [1.0]]))
    assert A[0, 0, 2] == pytest.approx(-7.2748 * 0.6) and A[2, 0, 2] == pytest.approx(-7.2748 * 1.4)
    assert A[1, 1, 2] == pytest.approx(0.9276) and A[2, 1, 2] == pytest.approx(0.9276 * 1.4)
    np.testing.assert_array_equal(B[0], B[2])
    assert B[0][4, 0] == 64.94 and B[0][0, 1] == -0.0706
    np.testing.assert_array_equal(f16.Q, np.diag([1e-1, 1e2, 1e-2, 1.0, 1e-3]))
    np.testing.assert_array_equal(f16.R, np.diag([1e2, 5e-3]))
    # The open-loop nominal A has an unstable eigenvalue at +0.293 (test/data/references.yaml).
    assert np.linalg.eigvals(f16.nominal()[0]).real.max() == pytest.approx(
        references()['f16']['open_loop_max_real_eig']['value'], abs=1e-6)


def test_node_sections_merge_over_the_wildcard(f16_yaml, nodes_yaml):
    files = [f16_yaml, nodes_yaml]
    pc = read_parameters(files, 'pc_synthesis')
    mc = read_parameters(files, 'mc_synthesis')
    assert pc['method'] == 'pc' and pc['order'] == 5
    assert mc['method'] == 'mc' and mc['samples'] == 200 and mc['seed'] == 0
    assert pc['model.A'] == mc['model.A']
    # /**/mc_synthesis: the same settings in any namespace, none at another node.
    assert read_parameters(files, '/robot1/mc_synthesis') == mc
    nobody = read_parameters(files, 'nobody')
    assert 'method' not in nobody and nobody['model.A'] == pc['model.A']
    # The model file holds the model alone.
    assert all(k.startswith('model.') for k in read_parameters(f16_yaml, 'pc_synthesis'))


def test_installed_default_is_the_repository_file(f16_yaml):
    assert default_params_file().read_text() == f16_yaml.read_text()
    assert load_model().hash == load_model(f16_yaml).hash


def _write(tmp_path, body):
    p = tmp_path / 'model.yaml'
    p.write_text(textwrap.dedent(body))
    return p


GOOD = """\
/**:
  ros__parameters:
    model:
      states: [x1, x2]
      inputs: [u]
      uncertainty:
        names: [k]
        densities: ['normal(0, 0.1)']
      A: ['0', '1', '-2*(1 + k)', '-0.5']
      B: [0.0, 1.0]
      Q: [1.0, 0.0, 0.0, 1.0e0]
      R: [1e-1]
"""


def test_ros_float_syntax_and_a_small_model(tmp_path):
    m = load_model(_write(tmp_path, GOOD))
    assert m.n == 2 and m.m == 1 and m.R[0, 0] == pytest.approx(0.1)


@pytest.mark.parametrize(('old', 'new', 'fragment'), [
    ("A: ['0', '1', '-2*(1 + k)', '-0.5']", "A: ['0', '1', '-2*(1 + k)']",
     'model.A must have 2x2 = 4 entries (row-major), got 3'),
    ("A: ['0', '1', '-2*(1 + k)', '-0.5']", "A: ['0', '1', '-2*(1 + z)', '-0.5']",
     "model.A[1,0] = '-2*(1 + z)': unknown name 'z'"),
    ("A: ['0', '1', '-2*(1 + k)', '-0.5']", "A: ['0', '1', '__import__', '-0.5']",
     "model.A[1,0] = '__import__': unknown name '__import__'"),
    ("A: ['0', '1', '-2*(1 + k)', '-0.5']", "A: ['0', '1', '-2*k**0.5', '-0.5']",
     'model.A[1,0]'),
    ("A: ['0', '1', '-2*(1 + k)', '-0.5']", "A: ['0', '1', 'nan', '-0.5']",
     "model.A[1,0] = 'nan': unknown name 'nan'"),
    ('B: [0.0, 1.0]', 'B: [0, 1.0]', 'model.B: list mixes double and integer values'),
    ('B: [0.0, 1.0]', 'B: [0.0, 1.0, 2.0]', 'model.B must have 2x1 = 2 entries'),
    ('R: [1e-1]', 'R: [-1.0]', 'model.R must be positive definite'),
    ('R: [1e-1]', 'R: [.nan]', 'model.R[0] is not finite'),
    ('Q: [1.0, 0.0, 0.0, 1.0e0]', 'Q: [1.0, 0.5, 0.0, 1.0]', 'model.Q must be symmetric'),
    ('Q: [1.0, 0.0, 0.0, 1.0e0]', 'Q: [1.0, 0.0, 0.0]', 'model.Q must be 2x2'),
    ('Q: [1.0, 0.0, 0.0, 1.0e0]', 'Q: [1.0, 2.0, 2.0, 1.0]', 'model.Q must be positive semidef'),
    ("densities: ['normal(0, 0.1)']", "densities: ['normal(0, -0.1)']",
     'model.uncertainty.densities[k]: normal(mu, sigma) needs sigma > 0'),
    ("densities: ['normal(0, 0.1)']", "densities: ['normal(0, 0.1)', 'uniform(0, 1)']",
     'model.uncertainty.densities has 2 entries, but model.uncertainty.names has 1'),
    ('inputs: [u]', 'inputs: [u]\n      Z: [1.0]', "unknown model key 'model.Z'"),
    ('inputs: [u]', 'inputs: []', 'model.inputs: empty lists have no ROS type'),
    ('      R: [1e-1]\n', '', "missing model key 'model.R'"),
])
def test_errors_name_the_key(tmp_path, old, new, fragment):
    assert old in GOOD
    path = _write(tmp_path, GOOD.replace(old, new))
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        load_model(path)


def test_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_model(_write(tmp_path, 'a: [1, 2\n'))
    with pytest.raises(ConfigError, match='needs a "ros__parameters:" map'):
        load_model(_write(tmp_path, 'node:\n  model: 1\n'))
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        load_model(tmp_path / 'missing.yaml')


def test_round_trip_through_flat_parameters(f16):
    again = model_from_parameters(parameters_of(f16))
    assert again.hash == f16.hash
    pts = np.linspace(-1, 1, 7)[:, None]
    np.testing.assert_array_equal(again.matrices(pts)[0], f16.matrices(pts)[0])
