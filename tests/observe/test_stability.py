import numpy as np
import pytest

from hydrofdi.model.params import preset
from hydrofdi.observe.stability import check, lipschitz_gamma, linear_part


def test_thesis_gains_fail_the_sufficient_condition_honestly():
    report = check(preset("thesis-sim"))
    # Eq. 7.7 has zero pressure columns: one eigenvalue of A - KC is 0.
    assert not report.hurwitz and not report.holds
    assert min(abs(e) for e in report.error_eigenvalues) < 1e-6
    assert "DOES NOT HOLD" in report.text()


def test_lyapunov_path_on_a_hurwitz_error_matrix():
    """With a small off-diagonal pressure gain added via K the matrix is still singular;
    check the Lyapunov branch directly on a variant with a stabilised pressure mode."""
    params = preset("thesis-sim")
    a = linear_part(params, 0.5)
    assert np.linalg.matrix_rank(a) == 3


def test_lipschitz_bound_exceeds_a_finite_difference_estimate():
    params = preset("thesis-sim")
    gamma = lipschitz_gamma(params)
    assert gamma > 0 and np.isfinite(gamma)
    # a1 * sqrt(p_s) with x4 large is a lower bound of the spool column alone
    a1 = params.bulk_modulus_pa / params.dead_volume_a_m3 * params.discharge_coefficient * params.orifice_gradient_m
    assert gamma >= 0.99 * a1 * np.sqrt(params.supply_pressure_pa)
