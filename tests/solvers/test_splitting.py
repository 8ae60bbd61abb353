"""Operator splitting through the Stepper protocol: Godunov is first order, Strang second."""

import numpy as np
import pytest
from scipy.linalg import expm

import davinci_fluids as dv
from davinci_fluids.analysis.budgets import BudgetIncrement

pytestmark = pytest.mark.convergence

ROTATION = np.array([[0.0, -1.0], [1.0, 0.0]])
DAMPING = np.array([[-1.0, 0.0], [0.0, -3.0]])  # does not commute with the rotation


class Report:
    def __init__(self, velocity):
        self.velocity = velocity
        self.terms = {"change": dv.Term(velocity, "cells", "1", "new state")}
        self.certificate = None


class Linear:
    """The exact flow of u' = A u in every cell of a small 1D grid (state (2, n))."""

    name = "linear"
    fields = (dv.FieldSpec("velocity", "1", "u", components=("a", "b")),)

    def __init__(self, matrix):
        self.matrix = matrix
        self.grid = dv.CartesianGrid(("x",), (0.0,), (1.0,), (3,))
        self.mass = np.ones(3)

    def initial_velocity(self, spec):
        return np.array(spec, dtype=float)

    def step(self, velocity, t, dt):
        return Report(expm(self.matrix * dt) @ velocity)

    def blank_terms(self):
        return {"change": np.full((2, 3), np.nan)}

    def budget_increment(self, before, report, t_new):
        return BudgetIncrement(work_forcing=1.0)  # counts the substeps

    def get_state(self):
        return None

    def set_state(self, state):
        pass

    def settings(self):
        return {}


def _final_error(scheme, steps, t_end=1.0):
    split = dv.SplitStepper([Linear(ROTATION), Linear(DAMPING)], scheme)
    u0 = np.array([[1.0, 0.5, -1.0], [0.0, 1.0, 2.0]])
    ds = dv.Simulation(split, u0, t_end=t_end, dt=t_end / steps, snapshots=2).run()
    exact = expm((ROTATION + DAMPING) * t_end) @ u0
    assert ds.velocity.dims == ("time", "velocity_component", "x")
    return float(np.abs(ds.velocity.values[-1] - exact).max()), ds


@pytest.mark.parametrize("scheme, order", [("godunov", 1.0), ("strang", 2.0)])
def test_splitting_order(scheme, order):
    errors = [_final_error(scheme, n)[0] for n in (20, 40, 80)]
    slopes = -np.diff(np.log(errors)) / np.log(2.0)
    assert np.all(np.abs(slopes - order) < 0.1), slopes


def test_split_budget_adds_every_substep():
    _, ds = _final_error("strang", 10)
    assert ds.work_forcing.values[-1] == 30.0  # 3 substeps per step, 10 steps
