"""The Matsuoka CPG against an independent high-accuracy ODE solution (scipy solve_ivp)."""

import csv
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mjx_cpg import cpg


def reference_rhs(k_f, literal=False):
    """Eq. (1)-(2) written out independently of mjx_cpg.cpg, with w_ij from neuron i onto j
    (or, with `literal`, neuron i inhibited by sum_j w_ij y_j)."""
    w = np.array([[0, 0, 2, 0.5], [0.5, 0, 0, 2], [2, 0.5, 0, 0], [0, 2, 0.5, 0]], float)

    def rhs(_, x):
        u, v = x[:4], x[4:]
        y = np.maximum(u, 0)
        if literal:
            inhibition = np.array([sum(w[i, j] * y[j] for j in range(4)) for i in range(4)])
        else:
            inhibition = np.array([sum(w[i, j] * y[i] for i in range(4)) for j in range(4)])
        return np.concatenate([(-u - inhibition - 2.5 * v + 0.4111) / (0.28 * k_f),
                               (-v + y) / (0.4977 * k_f)])

    return rhs


def peaks(t, y):
    """Times of the local maxima of y (parabolic refinement), y above 10% of its max."""
    i = np.where((y[1:-1] > y[:-2]) & (y[1:-1] >= y[2:]) & (y[1:-1] > 0.1 * y.max()))[0] + 1
    a, b, c = y[i - 1], y[i], y[i + 1]
    return t[i] + 0.5 * (a - c) / (a - 2 * b + c) * (t[1] - t[0])


def period_and_lags(t, ys):
    p1 = peaks(t, ys[:, 0])
    period = np.mean(np.diff(p1))
    lags = [((peaks(t, ys[:, k])[1] - p1[0]) % period) / period * 360 for k in (1, 2, 3)]
    return period, np.array(lags)


@pytest.mark.parametrize("k_f", [1.0010, 0.6046])
def test_period_and_phase_match_solve_ivp(k_f):
    dt, seconds = 0.01, 12 * k_f * cpg.PERIOD_KF1
    ys = np.asarray(cpg.simulate(k_f, seconds, dt=dt))
    t = np.arange(len(ys)) * dt
    ref = solve_ivp(reference_rhs(k_f), (0, seconds), cpg.LIMIT_CYCLE_START, method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=np.arange(0, seconds, 1e-3))
    ref_y = np.maximum(ref.y[:4].T, 0)
    period, lags = period_and_lags(t, ys)
    ref_period, ref_lags = period_and_lags(ref.t, ref_y)
    assert abs(period - ref_period) / ref_period < 0.01
    np.testing.assert_allclose(lags, ref_lags, atol=0.01 * 360)
    # and the whole waveform, not just its peaks: same outputs within 1% of their amplitude
    ref_at_ticks = ref_y[::10]  # reference sampled every 1 ms; the CPG every 10 ms
    n = min(len(ys), len(ref_at_ticks))
    np.testing.assert_allclose(ys[:n], ref_at_ticks[:n], atol=0.01 * ref_y.max())


def test_period_scales_with_kf():
    periods = []
    for k_f in (0.6046, 0.7410, 1.0010):
        ys = np.asarray(cpg.simulate(k_f, 10 * k_f * cpg.PERIOD_KF1, dt=0.005))
        periods.append(period_and_lags(np.arange(len(ys)) * 0.005, ys)[0])
    np.testing.assert_allclose(np.array(periods) / np.array([0.6046, 0.7410, 1.0010]),
                               cpg.PERIOD_KF1, rtol=2e-3)


def test_outputs_cycle_y1_y2_y3_y4_ninety_degrees_apart():
    ys = np.asarray(cpg.simulate(1.0, 8 * cpg.PERIOD_KF1, dt=0.005))
    _, lags = period_and_lags(np.arange(len(ys)) * 0.005, ys)
    np.testing.assert_allclose(lags, [90, 180, 270], atol=1.0)


def test_literal_table_ii_would_turn_the_other_way():
    """The transpose matters: the literal reading of Table II runs y1 -> y4 -> y3 -> y2."""
    sol = solve_ivp(reference_rhs(1.0, literal=True), (0, 40), cpg.LIMIT_CYCLE_START, rtol=1e-9,
                    atol=1e-11, t_eval=np.arange(30, 40, 1e-3))  # past the switch-over transient
    _, lags = period_and_lags(sol.t, np.maximum(sol.y[:4].T, 0))
    np.testing.assert_allclose(lags, [270, 180, 90], atol=1.0)


def test_start_state_is_on_the_limit_cycle_at_the_y1_peak():
    ys = np.asarray(cpg.simulate(1.0, cpg.PERIOD_KF1, dt=0.001))
    assert ys[0, 0] == pytest.approx(ys[:, 0].max(), abs=1e-5)
    # one period later the outputs repeat (a start off the cycle would still be converging)
    np.testing.assert_allclose(ys[-1], ys[0], atol=2e-3)


def test_feedback_input_changes_the_rhythm():
    base = np.asarray(cpg.simulate(1.0, 3.0, dt=0.01))
    s = cpg.initial_state()
    pushed = []
    for _ in range(len(base)):
        pushed.append(np.asarray(s.y))
        s = cpg.step(s, 0.01, 1.0, f=np.array([0.2, 0.2, -0.2, -0.2]))
    assert np.abs(np.array(pushed) - base).max() > 0.05


def test_cli_writes_csv_and_plot(tmp_path):
    csv_path, png = tmp_path / "cpg.csv", tmp_path / "cpg.png"
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.cpg", "--kf", "0.741", "--seconds", "10",
                        "--csv", str(csv_path), "--plot", str(png)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    with open(csv_path) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "y1", "y2", "y3", "y4"]
    data = np.array(rows[1:], float)
    assert data[-1, 0] == pytest.approx(10.0)
    assert len(data) >= 100 * 10
    assert np.all(np.diff(data[:, 0]) > 0) and data[:, 1:].min() >= 0
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args", [["--kf", "0"], ["--seconds", "-1"], ["--seconds", "1e9"],
                                  ["--dt", "0.1"], ["--plot", "PLOT.txt"],
                                  ["--csv", "/proc/cpg.csv"]])
def test_cli_rejects_bad_input_in_one_line_before_integrating(args, tmp_path, capsys):
    """In-process through cli.run, as `python -m mjx_cpg.cpg` runs it; nothing is written."""
    from mjx_cpg import cli, cpg

    args = [a.replace("PLOT", str(tmp_path / "cpg")) for a in args]
    assert cli.run(cpg.main, args) == 2
    out = capsys.readouterr()
    assert out.err.startswith("error: ") and len(out.err.strip().splitlines()) == 1
    assert out.out == "" and not list(tmp_path.iterdir())


def test_cli_argparse_errors_exit_2():
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.cpg", "--kf", "abc"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "error:" in r.stderr


def test_phase_read_off_the_state_is_the_phase_of_the_limit_cycle():
    """cpg.phase_deg inverts state_at_phase around the cycle (within 4 degrees: the angle of
    (u1 - u3, u2 - u4) is not uniform in time) and rises monotonically with it, and the numpy
    controller reads the same phase."""
    from mjx_cpg import standalone

    phases = np.arange(0.0, 360.0, 7.5)
    read = np.array([float(cpg.phase_deg(cpg.state_at_phase(p))) for p in phases])
    err = (read - phases + 180.0) % 360.0 - 180.0
    assert np.abs(err).max() < 4.0 and np.abs(err).max() > 0.1
    assert np.all(np.diff(np.unwrap(np.deg2rad(read))) > 0)
    for p in (10.0, 200.0):
        s = cpg.state_at_phase(p)
        x = np.concatenate([np.asarray(s.u), np.asarray(s.v)])
        assert standalone.phase_deg(x) == pytest.approx(float(cpg.phase_deg(s)), abs=1e-4)
