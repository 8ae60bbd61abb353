import sys

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "tests"))
from plane_helpers import LOG_P1, plane_solver, run_plane, walls_of  # noqa

_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]


def galilean_pair(n: int, V: float, T: float, tolerance: float = 1e-6, order: int = 2):
    """Study 2's two runs at n²: the bump (A) and the bump carried by (V, 0) (B), periodic,
    friction 0.3, loop dt = T/(n/2), at the given solver ``tolerance`` and transport
    ``order``; and the shift V T in cells (exact when V T is a multiple of the cell size)."""
    dt = T / (n // 2)

    def solver():
        return plane_solver((n, n), friction=0.3, tolerance=tolerance, order=order)

    a = run_plane(solver(), BUMP, t_end=T, dt=dt, snapshots=2)
    b = run_plane(solver(), [f"{V}+{BUMP[0]}", BUMP[1]], t_end=T, dt=dt, snapshots=2)
    return a, b, round(V * T * n)
