"""The user laws the tests fly: the template of ``tiltsitl controller new`` changed by hand, and
a law that raises at t = 3 s (both written outside the package, as a user's would be)."""

from pathlib import Path

from sim.cli.main import main as tiltsitl

RAISER = '''
from autopilot.control import control_law
from autopilot.control.hover_hold import HoverHold


@control_law("raiser", "hover-hold that divides by zero from t = 3 s", full_actuation=True,
             build=lambda cls, ctx, **o: cls(ctx.airframe, ctx.allocator.rank))
class Raiser(HoverHold):
    def update(self, state, sp):
        if state.t >= 3.0:
            return 1.0 / 0.0
        return super().update(state, sp)
'''
#: the line of RAISER that raises
RAISER_LINE = RAISER.splitlines().index("            return 1.0 / 0.0") + 1


def write_mylaw(folder: Path, kp: float = 4.0) -> str:
    """``tiltsitl controller new mylaw`` in ``folder``, changed by hand: the position gain's
    default ``kp`` and a declared altitude offset ``MYLAW_DZ`` (m, NED z) added to the setpoint.
    Returns its spec ``FILE.py:Mylaw``."""
    assert tiltsitl(["controller", "new", "mylaw", "--dir", str(folder)]) == 0
    path = folder / "mylaw.py"
    text = path.read_text()
    text = text.replace('Param("MYLAW_KP", 4.0,', f'Param("MYLAW_KP", {kp!r},')
    dz = 'Param("MYLAW_DZ", 0.0, -2.0, 2.0, "m", "offset of the held altitude (NED z)", option="dz"),'
    text = text.replace('        Param("MYLAW_KW",', f'        {dz}\n        Param("MYLAW_KW",')
    text = text.replace("def __init__(self, airframe, kp=4.0, kd=4.0, kr=25.0, kw=10.0):",
                        f"def __init__(self, airframe, kp={kp!r}, kd=4.0, kr=25.0, kw=10.0, dz=0.0):\n"
                        "        self.dz = np.array([0.0, 0.0, dz])")
    text = text.replace("(sp.position - state.position)", "(sp.position + self.dz - state.position)")
    path.write_text(text)
    return f"{path}:Mylaw"


def write_raiser(folder: Path) -> tuple[str, str]:
    """(the raiser's spec, ``file:line`` of its raise)."""
    path = folder / "raiser.py"
    path.write_text(RAISER)
    return f"{path}:Raiser", f"{path}:{RAISER_LINE}"
