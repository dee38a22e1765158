"""``pc-robust compare``: runs of several designs, read back and compared without ROS."""

from __future__ import annotations

import argparse
import csv
import json
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla
from truth import references

from pc_robust_ros import __version__
from pc_robust_ros.analysis import CompareError, compare, fit_decay_rate, quantile, read_run
from pc_robust_ros.analysis.summary import DesignSummary
from pc_robust_ros.cli.compare import add_arguments, run
from pc_robust_ros.core import SynthesisResult, synthesize
from pc_robust_ros.core.draws import draw_deltas, draw_initial_states
from pc_robust_ros.core.simulate import simulate
from pc_robust_ros.report.compare_outputs import write_outputs
from pc_robust_ros.report.tables import CSV_COLUMNS, format_tables
from pc_robust_ros.runs import RunReader
from pc_robust_ros.runs.simulation import SimulationLog, design_label, report_topic

SAMPLES, STEPS, DT = 200, 200, 0.05
LABELS = ['PC order 5', 'MC S=50 seed 1', 'worst case', 'zero']


def write_sim_run(log_dir, model, K, deltas, x0, *, dt=DT, steps=STEPS, report=None,
                  gain_topic='/pc_synthesis/gain', node='/f16_sim', seed=0, x0_mode='random',
                  chunk_size=64 * 1024, t0_ns=1_700_000_000_000_000_000, sample_time=None,
                  label_report=True):
    """Write a run through the simulator node's own log (runs.simulation.SimulationLog).

    ``sample_time``: None writes a run_info without the controller keys (a run of an
    older simulator, continuous); a number, the controller sample time used.
    ``label_report``: name the run from the report (False: from the gain topic, for a
    report that does not read). Returns the run directory and the SimulationResult it logs.
    """
    res = simulate(model, K, deltas, x0, dt, steps, sample_time=sample_time or 0.0)
    design = design_label(gain_topic, SynthesisResult.from_dict(report)
                          if report is not None and label_report else None)
    info = {'run_id': f'{t0_ns // 1_000_000}_{design}', 'design': design,
            'gain_topic': gain_topic, 'gain': np.asarray(K).tolist(), 'seed': seed,
            'samples': int(deltas.shape[0]), 'dt': dt, 'steps': steps, 'duration': steps * dt,
            'model_hash': model.hash, 'start_stamp_ns': t0_ns, 'x0_mode': x0_mode,
            'report_topic': report_topic(gain_topic), 'has_report': report is not None}
    if sample_time is not None:
        info.update({'controller_sample_time': float(sample_time),
                     'design_sample_time': float((report or {}).get('sample_time') or 0.0),
                     'hold_steps': round(sample_time / dt)})
    log = SimulationLog(log_dir, design, node=node, model=model, info=info, version=__version__,
                        stamp='2025_01_01-00_00_00', chunk_size=chunk_size, flush_period_s=None)
    info['log_path'] = str(log.path)
    report_text = None
    if report is not None:
        full = {**report, 'parameters': {}, 'model_hash': model.hash,
                'node': gain_topic.rpartition('/')[0] or '/', 'wall_time_s': 0.1,
                'gain_published': True}
        report_text = json.dumps(full, allow_nan=False)
    log.write_design(K, report_text, t0_ns - 10)
    log.write_start(json.dumps(info), deltas, res.x[0], t0_ns)
    for k in range(1, steps + 1):
        x = res.x[k]
        log.write_step(x, res.u[k], float(np.mean(np.sum(x * x, axis=1))), t0_ns + 1000 * k)
    log.close()
    return log.path, res


@pytest.fixture(scope='module')
def designs(f16):
    pc = synthesize(f16, 'pc', order=5)
    mc = synthesize(f16, 'mc', samples=50, seed=1)
    wc = synthesize(f16, 'worst_case')
    assert pc.ok and mc.ok and wc.ok
    return {'pc': pc, 'mc': mc, 'wc': wc}


@pytest.fixture(scope='module')
def draws(f16):
    rng = np.random.default_rng(7)
    deltas = draw_deltas(rng, f16, SAMPLES)
    x0 = draw_initial_states(rng, SAMPLES, f16.n, 'random')
    return deltas, x0


@pytest.fixture(scope='module')
def runs(tmp_path_factory, f16, designs, draws):
    """PC, MC and K = 0 on common Δ and x0, and PC on Δ inside its certified interval."""
    base = tmp_path_factory.mktemp('runs')
    deltas, x0 = draws
    out = {}
    for key, r in designs.items():
        out[key] = write_sim_run(base, f16, r.K, deltas, x0, report=r.to_dict(),
                                 gain_topic=f'/{key}_synthesis/gain')
    out['zero'] = write_sim_run(base, f16, np.zeros((f16.m, f16.n)), deltas, x0,
                                gain_topic='/zero/gain')
    lo, hi = designs['pc'].certified_region.bounds[0]
    inside = np.random.default_rng(8).uniform(lo, hi, (SAMPLES, 1))
    out['pc_inside'] = write_sim_run(base / 'inside', f16, designs['pc'].K, inside, x0,
                                     report=designs['pc'].to_dict(),
                                     gain_topic='/pc_synthesis/gain')
    return out


@pytest.fixture(scope='module')
def comparison(runs):
    return compare([runs[k][0] for k in ('pc', 'mc', 'wc', 'zero')])


def by_label(comp):
    return {d.label: d for d in comp.designs}


def test_labels_stability_and_common_random_numbers(comparison):
    d = by_label(comparison)
    assert list(d) == LABELS
    assert comparison.common_random_numbers is True
    assert comparison.warnings == ()
    pc, mc, wc, zero = d.values()
    # PC order 5 is robustly stable on the whole support U[-1, 1].
    assert pc.summary.stability.stable_fraction == 1.0
    assert mc.summary.stability.stable_fraction == 1.0
    assert pc.summary.stability.max_real_eig_max == pytest.approx(-0.1133, abs=2e-3)
    # The open loop is unstable at every Δ (+0.293 at Δ = 0).
    assert zero.summary.stability.stable_fraction == 0.0
    assert zero.max_real_eig.min() > 0.25
    for x in d.values():
        assert x.summary.stability.diverged_fraction == 0.0
        assert not x.data.truncated and x.data.steps_read == STEPS
        assert x.warnings == ()
    assert pc.summary.synthesis.lmi_size == 72
    assert mc.summary.synthesis.scenario_epsilon == pytest.approx(
        references()['scenario_epsilon']['samples'][50], abs=1e-5)


def test_mean_square_matches_the_simulation_and_the_logged_topic(comparison, runs):
    pc = by_label(comparison)['PC order 5']
    res = runs['pc'][1]
    assert pc.t == pytest.approx(np.arange(STEPS + 1) * DT, abs=1e-12)
    truth = np.mean(np.sum(res.x ** 2, axis=2), axis=1)
    np.testing.assert_allclose(pc.mean_square, truth, rtol=1e-13)
    with RunReader(runs['pc'][0]) as r:
        logged = r.series('/f16_sim/mean_square').values
    np.testing.assert_allclose(pc.mean_square[1:], logged, rtol=1e-13)
    assert pc.summary.mean_square.logged_max_rel_diff < 1e-12


def test_cost_against_an_independent_integration(f16, comparison, runs, draws, designs):
    deltas, x0 = draws
    pc = by_label(comparison)['PC order 5']
    K = designs['pc'].K
    QK = f16.Q + K.T @ f16.R @ K
    T = STEPS * DT
    for s in (0, 17, 123, 199):
        A, B = f16.matrices(deltas[s:s + 1])
        Acl = A[0] + B[0] @ K
        # Trapezoid over the same grid, with scipy's expm.
        Phi = sla.expm(Acl * DT)
        xs = [x0[s]]
        for _ in range(STEPS):
            xs.append(Phi @ xs[-1])
        f = np.array([x @ QK @ x for x in xs])
        trap = DT * (f.sum() - 0.5 * (f[0] + f[-1]))
        assert pc.cost[s] == pytest.approx(trap, rel=1e-9)
        # The exact integral x0'(P - Phi_T' P Phi_T)x0, P from the Lyapunov equation.
        P = sla.solve_continuous_lyapunov(Acl.T, -QK)
        PhiT = sla.expm(Acl * T)
        exact = x0[s] @ (P - PhiT.T @ P @ PhiT) @ x0[s]
        assert pc.cost[s] == pytest.approx(exact, rel=2e-2)
        assert pc.summary.cost.lyapunov_per_plant[s] == pytest.approx(
            x0[s] @ P @ x0[s], rel=1e-9)
    c = pc.summary.cost
    assert c.mean == pytest.approx(pc.cost.mean())
    assert c.p95 == pytest.approx(np.percentile(pc.cost, 95))
    assert c.worst == pc.cost.max() and c.worst_plant == int(np.argmax(pc.cost))
    assert c.expected_cost_report == pytest.approx(1035.67, rel=1e-4)
    # A horizon cost stays below the infinite-horizon cost of the same plant, up to the
    # trapezoid's overestimate of the fast transient (the integrand is convex there).
    assert np.all(pc.cost <= c.lyapunov_per_plant * 1.05)
    assert c.lyapunov_mean == pytest.approx(c.mean, rel=0.1)


def test_the_certified_bound_holds_where_the_plants_are_certified(comparison, runs, designs):
    pc = by_label(comparison)['PC order 5']
    cert = pc.summary.certificate
    P = designs['pc'].P
    w = np.linalg.eigvalsh(P)
    assert cert.kappa == pytest.approx(w[-1] / w[0], rel=1e-9)
    assert cert.alpha == designs['pc'].alpha
    np.testing.assert_allclose(pc.bound, cert.kappa * pc.mean_square[0]
                               * np.exp(-cert.alpha * pc.t), rtol=1e-12)
    # U[-1, 1] draws: about 7% of the plants lie outside [-0.932, 0.932].
    lo, hi = designs['pc'].certified_region.bounds[0]
    inside = (runs['pc'][1].max_real_eig < 0)  # all stable, but not all certified
    assert inside.all()
    deltas = pc.data.deltas[:, 0]
    np.testing.assert_array_equal(pc.in_region, (deltas >= lo) & (deltas <= hi))
    assert 0.85 < cert.in_region_fraction < 1.0
    assert np.all(pc.covered[pc.in_region])  # convexity: the region satisfies the LMI
    assert cert.bound_holds_covered is True
    assert 'of probability 0.9325' in cert.statement
    # Every plant inside the region: the bound lies above the whole E|x|^2 curve.
    inside_run = compare([runs['pc_inside'][0]]).designs[0]
    assert inside_run.summary.certificate.in_region_fraction == 1.0
    assert np.all(inside_run.bound >= inside_run.mean_square)
    assert inside_run.summary.certificate.bound_holds_all is True
    # The worst-case design certifies the whole box: its bound covers every plant.
    wc = by_label(comparison)['worst case']
    assert wc.summary.certificate.in_region_fraction == 1.0
    assert wc.summary.certificate.covered_fraction == 1.0
    assert np.all(wc.bound >= wc.mean_square)
    # No report, no bound.
    assert by_label(comparison)['zero'].bound is None


def test_decay_rate_fit(comparison):
    t = np.linspace(0, 10, 201)
    fit = fit_decay_rate(t, 3.0 * np.exp(-0.7 * t), tail=0.5)
    assert fit['rate'] == pytest.approx(0.7, rel=1e-12)
    assert (fit['t_start'], fit['t_end'], fit['points']) == (5.0, 10.0, 101)
    pc, mc, wc, zero = comparison.designs
    for d in (pc, mc, wc):
        f = d.summary.decay
        assert f.rate > f.certified_alpha and f.exceeds_alpha is True
        assert f.t_start == pytest.approx(5.0) and f.tail == 0.5
    assert zero.summary.decay.rate < 0  # the open loop grows
    assert quantile([1.0, 2.0, np.inf], 0.99) == np.inf
    assert quantile([1.0, 2.0, 3.0], 0.5) == 2.0


@pytest.mark.slow  # over 5 s
def test_outputs_files_tables_and_report(comparison, tmp_path):
    files, warnings = write_outputs(comparison, tmp_path / 'cmp')
    assert warnings == []
    for key in ('mean_square', 'cost', 'eigenvalues', 'certified_mass'):
        assert files[key].read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    rows = list(csv.DictReader(open(files['csv'])))
    assert [r['label'] for r in rows] == LABELS
    assert list(rows[0]) == list(CSV_COLUMNS)
    assert float(rows[0]['stable_fraction']) == 1.0 and rows[3]['trace_y'] == ''
    doc = json.loads(files['json'].read_text())
    assert doc['common_random_numbers'] is True
    d0 = doc['designs'][0]
    assert len(d0['mean_square']['value']) == STEPS + 1
    assert len(d0['cost']['per_plant']) == SAMPLES
    assert len(d0['certificate']['bound']) == STEPS + 1
    assert d0['synthesis']['certified_mass'] == pytest.approx(
        references()['f16']['pc_certified_mass']['orders'][5], abs=1e-5)
    md = files['report'].read_text()
    for key in ('mean_square', 'cost', 'eigenvalues', 'certified_mass'):
        assert f']({files[key].name})' in md
    assert '| PC order 5 |' in md and '## Certificates' in md
    text = format_tables(comparison)
    assert max(len(line) for line in text.splitlines()) <= 100
    assert 'PC order 5' in text and '100.0%' in text
    # compare.json reads back as the typed summary, and writes the same JSON.
    for d in doc['designs']:
        back = DesignSummary.from_dict(d)
        assert json.dumps(back.to_dict(), allow_nan=False) == json.dumps(d, allow_nan=False)
    zero = comparison.designs[-1].summary
    assert back.label == zero.label == 'zero' and back.certificate is None
    assert back.cost.mean == zero.cost.mean and np.array_equal(back.K, zero.K)


def _parser():
    p = argparse.ArgumentParser(prog='pc-robust compare')
    add_arguments(p)
    return p


@pytest.mark.slow  # over 5 s
def test_cli_json_and_table(runs, tmp_path, capsys):
    paths = [str(runs[k][0]) for k in ('pc', 'mc', 'wc', 'zero')]
    code = run(_parser().parse_args([*paths, '--out', str(tmp_path / 'a'), '--json']))
    out = capsys.readouterr()
    assert code == 0 and out.err == ''
    doc = json.loads(out.out)
    assert [d['label'] for d in doc['designs']] == LABELS
    assert (tmp_path / 'a' / 'mean_square.png').exists()
    code = run(_parser().parse_args([*paths, '--out', str(tmp_path / 'a'), '--no-plots']))
    out = capsys.readouterr()
    assert code == 0 and 'Synthesis' in out.out and 'report.md' in out.out
    assert out.out.splitlines()[0] == 'Design comparison, model 618388350978fb7d: 4 runs'
    # The plots of the earlier comparison are gone, and the report names none.
    assert not (tmp_path / 'a' / 'mean_square.png').exists()
    assert '.png' not in (tmp_path / 'a' / 'report.md').read_text()


def test_a_cut_off_run_gives_a_warning_and_partial_results(runs, tmp_path, capsys):
    src = runs['pc'][0]
    cut = tmp_path / 'cut'
    shutil.copytree(src, cut)
    mcap = next(cut.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    d = read_run(cut)
    assert d.truncated and 0 < d.steps_read < STEPS
    comp = compare([runs['mc'][0], cut])
    pc = comp.designs[1]
    assert any('cut off' in w for w in pc.warnings)
    assert pc.summary.stability.stable_fraction == 1.0
    assert pc.cost is not None and pc.summary.cost.horizon_s < STEPS * DT
    np.testing.assert_allclose(pc.mean_square, runs['pc'][1].x[:len(pc.t)].__pow__(2)
                               .sum(axis=2).mean(axis=1), rtol=1e-13)
    assert any('horizons differ' in w for w in comp.warnings)
    code = run(_parser().parse_args([str(runs['mc'][0]), str(cut), '--no-plots', '--out',
                                     str(tmp_path / 'o')]))
    err = capsys.readouterr().err
    assert code == 0 and 'warning' in err and 'cut off' in err
    assert 'cut off' in (tmp_path / 'o' / 'report.md').read_text()
    # A flipped byte inside a chunk: read up to the damage, with a warning.
    bad = tmp_path / 'corrupt.mcap'
    raw = bytearray(next(src.glob('*.mcap')).read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    bad.write_bytes(raw)
    c = compare([bad]).designs[0]
    assert c.data.truncated and any('corrupt' in w for w in c.warnings)
    assert c.summary.stability.stable_fraction == 1.0


def test_different_draws_are_flagged(f16, runs, designs, tmp_path):
    comp = compare([runs['pc'][0], runs['pc_inside'][0]])
    assert comp.common_random_numbers is False
    assert any('not on common random numbers' in w for w in comp.warnings)
    assert [d.label for d in comp.designs] == ['PC order 5 #1', 'PC order 5 #2']


def test_a_report_that_does_not_read_is_left_out_by_name(f16, designs, draws, tmp_path):
    deltas, x0 = draws
    report = {**designs['pc'].to_dict(), 'sample_time': 'fast'}
    run_dir, _ = write_sim_run(tmp_path, f16, designs['pc'].K, deltas[:20], x0[:20],
                               steps=20, report=report, label_report=False)
    d = compare([run_dir]).designs[0]
    assert d.data.report is None and d.summary.synthesis is None
    assert ("/pc_synthesis/report is not a synthesis report (sample_time must be a number or "
            "null, got 'fast'): it is left out") in d.warnings
    assert 'run_info says a synthesis report was logged, but it is not in the file' in \
        d.warnings


def test_a_path_that_is_not_a_run_is_a_clear_error(tmp_path, capsys):
    (tmp_path / 'notes.txt').write_text('not a run\n')
    (tmp_path / 'empty').mkdir()
    for p in (tmp_path / 'notes.txt', tmp_path / 'empty', tmp_path / 'missing'):
        with pytest.raises(CompareError, match='not a run'):
            read_run(p)
        code = run(_parser().parse_args([str(p), '--out', str(tmp_path / 'o')]))
        err = capsys.readouterr().err
        assert code == 2
        assert len(err.strip().splitlines()) == 1 and re.match(r'pc-robust compare: error: ',
                                                               err)
    assert not (tmp_path / 'o').exists()


def test_bad_options_are_a_clear_error(runs, tmp_path, capsys):
    code = run(_parser().parse_args([str(runs['pc'][0]), '--tail', '0', '--out',
                                     str(tmp_path / 'o')]))
    assert code == 2 and '--tail must be in (0, 1]' in capsys.readouterr().err
    (tmp_path / 'file').write_text('')
    code = run(_parser().parse_args([str(runs['pc'][0]), '--out', str(tmp_path / 'file')]))
    err = capsys.readouterr().err
    assert code == 2 and 'cannot write the outputs' in err and len(err.splitlines()) == 1


def test_diverged_plants_are_found_in_the_logged_states(f16, designs, draws, tmp_path):
    deltas, _ = draws
    K = -0.2 * designs['pc'].K  # max Re eig about +1.6: past 1e6 |x0| in about 7 s
    path, res = write_sim_run(tmp_path, f16, K, deltas, np.ones(f16.n), x0_mode='fixed',
                              gain_topic='/bad/gain')
    assert res.diverged.all()
    comp = compare([path])
    d = comp.designs[0]
    np.testing.assert_array_equal(d.diverged, res.diverged)
    st = d.summary.stability
    assert st.diverged_fraction == 1.0 and st.stable_fraction == 0.0
    assert st.first_divergence_step == res.diverged_step.min()
    assert np.all(np.isinf(d.cost)) and d.summary.cost.mean == np.inf
    doc = comp.to_dict()
    assert doc['designs'][0]['cost']['mean'] is None  # JSON has no inf
    assert 'inf' in format_tables(comp)
    files, _ = write_outputs(comp, tmp_path / 'out')
    assert 'cost' not in files  # no finite cost to draw
    assert 'mean_square' in files and 'eigenvalues' in files


def test_the_library_imports_neither_matplotlib_nor_rclpy():
    code = ('import sys, pc_robust_ros.analysis, pc_robust_ros.cli.compare; '
            'print(sorted(m for m in ("matplotlib", "rclpy") if m in sys.modules))')
    env = {'PYTHONPATH': ':'.join(p for p in sys.path if p), 'PATH': '/usr/bin:/bin'}
    # -P: the working directory (the source tree) must not shadow the installed package.
    out = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                         env=env, check=True)
    assert out.stdout.strip() == '[]'


# -- continuous and sampled controllers side by side ---------------------------------

ZOH_T = 0.4  # 8 steps of DT per sample; the PC gain breaks on part of the support


def held_plant(A, B, T):
    """[Φ Γ] of one plant over T, with scipy's expm."""
    n, m = B.shape
    F = np.zeros((n + m, n + m))
    F[:n, :n], F[:n, n:] = A, B
    E = sla.expm(F * T)
    return E[:n, :n], E[:n, n:]


def discrete_lqr(model, T):
    """A discrete-time LQR gain for the nominal plant held over T (scipy, not the package)."""
    Ad, Bd = held_plant(*model.nominal(), T)
    S = sla.solve_discrete_are(Ad, Bd, model.Q * T, model.R * T)
    return -np.linalg.solve(model.R * T + Bd.T @ S @ Bd, Bd.T @ S @ Ad)


@pytest.fixture(scope='module')
def sampled_runs(tmp_path_factory, f16, designs, draws):
    """The PC gain continuous and sampled at ZOH_T, and a discrete design for ZOH_T."""
    base = tmp_path_factory.mktemp('sampled')
    deltas, x0 = draws
    pc = designs['pc']
    Kd = discrete_lqr(f16, ZOH_T)
    report = {'method': 'pc', 'order': 5, 'sample_time': ZOH_T, 'status': 'optimal',
              'K': Kd.tolist()}
    return {
        'continuous': write_sim_run(base / 'a', f16, pc.K, deltas, x0, report=pc.to_dict(),
                                    sample_time=0.0),
        'sampled': write_sim_run(base / 'b', f16, pc.K, deltas, x0, report=pc.to_dict(),
                                 sample_time=ZOH_T),
        'discrete': write_sim_run(base / 'c', f16, Kd, deltas, x0, report=report,
                                  gain_topic='/dpc_synthesis/gain', sample_time=ZOH_T),
    }


def test_continuous_and_sampled_runs_side_by_side(f16, sampled_runs, runs, comparison, draws,
                                                  tmp_path):
    deltas, x0 = draws
    comp = compare([sampled_runs[k][0] for k in ('continuous', 'sampled', 'discrete')])
    cont, slow, disc = comp.designs
    assert [d.summary.controller.label for d in comp.designs] == [
        'continuous', 'ZOH T=0.4 s', 'ZOH T=0.4 s']
    assert [d.summary.controller.design for d in comp.designs] == [
        'continuous', 'continuous', 'discrete']
    assert comp.common_random_numbers is True
    # A run logged with controller_sample_time 0 reads as one without the key.
    legacy = by_label(comparison)['PC order 5']
    for key in legacy.summary.stability.written_keys():
        assert np.array_equal(cont.summary.stability.value_of(key),
                              legacy.summary.stability.value_of(key)), key
    assert cont.summary.cost.mean == legacy.summary.cost.mean
    # Sampled: the exponent of the sampled loop, against scipy plant by plant.
    K = slow.data.K
    for s in (0, 17, 123, 199):
        A, B = f16.matrices(deltas[s:s + 1])
        Ad, Bd = held_plant(A[0], B[0], ZOH_T)
        rho = np.abs(np.linalg.eigvals(Ad + Bd @ K)).max()
        assert slow.max_real_eig[s] == pytest.approx(np.log(rho) / ZOH_T, rel=1e-9, abs=1e-12)
    # The continuous gain's fast mode breaks near T = 0.32 s, at every Δ.
    assert cont.summary.stability.stable_fraction == 1.0
    assert slow.summary.stability.stable_fraction == 0.0
    assert disc.summary.stability.stable_fraction == 1.0
    assert 'sampled with zero-order hold at T = 0.4 s' in slow.summary.stability.method
    # The infinite-horizon cost of the sampled loop: x0'P x0, P = M'PM + Q_T with Q_T
    # integrated by quadrature (independent of the Van Loan exponential and the doubling).
    from scipy.integrate import quad_vec

    Kd = disc.data.K
    n, m = f16.n, f16.m
    W = sla.block_diag(f16.Q, f16.R)
    for s in (0, 123):
        A, B = f16.matrices(deltas[s:s + 1])
        F = np.zeros((n + m, n + m))
        F[:n, :n], F[:n, n:] = A[0], B[0]
        G, _ = quad_vec(lambda tau, F=F: sla.expm(F.T * tau) @ W @ sla.expm(F * tau), 0, ZOH_T,
                        epsabs=0, epsrel=1e-12)
        IK = np.vstack([np.eye(n), Kd])
        Ad, Bd = held_plant(A[0], B[0], ZOH_T)
        P = sla.solve_discrete_lyapunov((Ad + Bd @ Kd).T, IK.T @ G @ IK)
        assert disc.summary.cost.lyapunov_per_plant[s] == pytest.approx(
            x0[s] @ P @ x0[s], rel=1e-8)
    assert np.all(np.isinf(slow.summary.cost.lyapunov_per_plant[slow.max_real_eig > 0]))
    # Warnings say what the certificate is checked against.
    assert ('the certificate is of a continuous-time design; it is checked on the loop '
            'sampled at T = 0.4 s') in slow.warnings
    assert 'M the loop sampled at T = 0.4 s' in slow.summary.certificate.statement
    # The table: the controller of each run, within 100 columns.
    text = format_tables(comp)
    assert max(len(line) for line in text.splitlines()) <= 100
    lines = text.splitlines()
    top = lines.index(next(line for line in lines if line.startswith('design')))
    cells = [re.split(r' {2,}', line.strip()) for line in lines[top:top + 5]]
    assert cells[0] == ['design', 'controller', 'gain', 'stable', 'diverged', 'E|x(T)|^2',
                        'cost mean', "x0'P x0"]
    assert [r[1:4] for r in cells[2:]] == [['continuous', 'continuous', '100.0%'],
                                           ['ZOH T=0.4 s', 'continuous', '0.0%'],
                                           ['ZOH T=0.4 s', 'discrete', '100.0%']]
    assert 'ρ(Φ_T+Γ_T K) < 1' in text
    # A comparison of continuous runs only is printed as before: no Controllers table.
    assert 'Controllers' not in format_tables(comparison)
    assert 'ZOH' not in format_tables(comparison) and 'ρ' not in format_tables(comparison)
    files, _ = write_outputs(comp, tmp_path / 'out', plots=False)
    csv_out = list(csv.DictReader(open(files['csv'])))
    assert [r['controller'] for r in csv_out] == ['continuous', 'ZOH T=0.4 s', 'ZOH T=0.4 s']
    assert [r['controller_sample_time'] for r in csv_out] == ['0.0', '0.4', '0.4']
    assert [r['design_sample_time'] for r in csv_out] == ['0.0', '0.0', '0.4']
    md = files['report'].read_text()
    assert '## Controllers' in md and '| ZOH T=0.4 s | discrete |' in md
    doc = json.loads(files['json'].read_text())
    assert doc['designs'][2]['controller'] == {'label': 'ZOH T=0.4 s', 'sample_time': 0.4,
                                               'design_sample_time': 0.4,
                                               'design': 'discrete'}


def test_a_sampled_certificate_and_cost_against_the_closed_form(tmp_path):
    from models import flat_model

    # x' = a x + b u, u = k x(jT): over a period x(jT + τ) = φ(τ) x_j, φ = 4 - 3 e^(τ/2).
    a, b, k, q, r, T, dt = 0.5, 1.0, -2.0, 2.0, 3.0, 0.25, 0.01
    model = flat_model([[repr(a)]], [[b]], [[q]], [[r]])

    def phi(tau):
        return np.exp(a * tau) + b * k * np.expm1(a * tau) / a

    rho = phi(T)
    rate = -2 * np.log(rho) / T  # V = x² shrinks by ρ² = e^(−rate T) a sample
    report = {'method': 'pc', 'order': 1, 'sample_time': T, 'status': 'optimal', 'K': [[k]],
              'P': [[1.0]], 'alpha': rate, 'certified_region': {'kind': 'support'}}
    x0 = np.array([[1.0], [-2.0], [0.5], [3.0]])
    path, res = write_sim_run(tmp_path, model, [[k]], np.zeros((4, 1)), x0, dt=dt, steps=400,
                              report=report, sample_time=T)
    d = compare([path]).designs[0]
    assert d.warnings == ()
    cert = d.summary.certificate
    assert cert.plant_decay_rate_min == pytest.approx(rate, rel=1e-12)
    assert cert.covered_fraction == 1.0 and cert.bound_holds_all is True
    assert cert.bound_holds_covered is True and 'at the samples' in cert.statement
    # Between the samples φ(τ)² lies above e^(−rate τ): the bound holds at the samples only.
    assert np.any(d.mean_square > d.bound * (1 + 1e-6))
    samples = np.arange(0, 401, 25)
    assert np.all(d.mean_square[samples] <= d.bound[samples] * (1 + 1e-12))
    # Cost: per period ∫ q φ(τ)² + r k² dτ x_j², summed: x0² Q_T / (1 − ρ²).
    from scipy.integrate import quad

    QT = quad(lambda tau: q * phi(tau) ** 2 + r * k * k, 0, T, epsabs=0, epsrel=1e-13)[0]
    exact = x0[:, 0] ** 2 * QT / (1 - rho ** 2)
    np.testing.assert_allclose(d.summary.cost.lyapunov_per_plant, exact, rtol=1e-11)
    horizon = exact * (1 - rho ** 32)  # 4 s = 16 samples
    err = np.abs(d.cost / horizon - 1).max()
    assert err < 1e-5, err  # the trapezoid's error on x'Qx; u'Ru is summed exactly
    assert d.max_real_eig == pytest.approx(np.log(rho) / T, rel=1e-12)
