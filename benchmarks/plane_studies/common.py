import sys

sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[2] / "tests"))
from plane_helpers import LOG_P1, plane_solver, run_plane, walls_of  # noqa

_F = "exp(-20*((x-0.5)**2+(y-0.5)**2))"
BUMP = [f"0.5*{_F}", _F]
