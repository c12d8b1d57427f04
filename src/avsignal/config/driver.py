"""The ``[driver]`` section: the human drivers' world, SUMO's IDM or the paper's."""

from __future__ import annotations

import enum
from dataclasses import dataclass

from avsignal.config.base import _fail, _validate, bounded


class DriverModel(enum.Enum):
    """Who drives the humans (and the AVs whenever they follow IDM)."""

    SUMO = "sumo"  # SUMO's own IDM: sees its leader far ahead, keeps the time gap tau
    # The paper's Section II-B IDM, commanded by the loop every step (avsignal.world.paper_driver):
    # leader and red light sensed only within d_follow, the eps-regularised gap term
    PAPER = "paper"


class DeltaV(enum.Enum):
    """The sign of the speed difference in the IDM's desired gap s* (paper model)."""

    # the paper's Eq. 3 as printed: Delta v = v_leader - v_i, entering s* with a plus sign,
    # so closing in on a slower leader shrinks s* (less braking)
    PAPER = "paper"
    TREIBER = "treiber"  # Treiber's IDM: Delta v = v_i - v_leader (closing in brakes harder)


class Integration(enum.Enum):
    """SUMO's position update (``--step-method.ballistic``)."""

    EULER = "euler"  # semi-implicit Euler: the vehicle moves by its new speed (SUMO's default)
    BALLISTIC = "ballistic"  # the mean of the old and new speed


class Insertion(enum.Enum):
    """SUMO's insertion checks for the arrivals (the vehicles' ``insertionChecks``)."""

    WORLD = "world"  # the driver model's own: sumo -> full, paper -> overlap
    FULL = "full"  # SUMO's: insert only where the vType's IDM gap (tau = 5 s) is safe
    OVERLAP = "overlap"  # the paper's: insert at p = 0 with the sampled speed unless it overlaps


@dataclass(frozen=True)
class Driver:
    """Human driver (Section II-B). AVs share it whenever they follow IDM.

    ``model`` picks the world: SUMO's IDM (default) or the paper's own IDM, which senses
    its leader and the red light only within ``d_follow`` and is commanded by the loop.
    accel and decel are not given by the paper (choice): SUMO's passenger-car defaults,
    a = 2.6 m/s^2 and b = 4.5 m/s^2. Measured (hdv, fixed time, seed 1, 1800 s): with
    Treiber's city values a = 1.0, b = 1.5 the IDM at tau = 5 s braked at emergencyDecel
    229 times at amber onsets and the junction passed 469 vehicles; with SUMO's defaults
    0 times and 692 vehicles (b alone, 1.5 -> 3.0, changed neither).
    """

    model: DriverModel = DriverModel.SUMO  # sumo | paper
    # [m/s^2] u_max, IDM maximum acceleration (choice, see above). [0.1, 10]: cars manage
    # 1-4 m/s^2, the quickest about 10 (1 g)
    accel: float = bounded(2.6, 0.1, 10.0, "m/s^2")
    # [m/s^2] IDM comfortable deceleration b = u_min (choice, see above). [0.1, 10]: as accel
    decel: float = bounded(4.5, 0.1, 10.0, "m/s^2")
    # [m/s^2] SUMO's physical braking limit (its default 9). [0.1, 15]: tyre friction
    # gives ~1 g on dry asphalt; 15 leaves room for what-if studies
    emergency_decel: float = bounded(9.0, 0.1, 15.0, "m/s^2")
    # [m] s0, IDM jam distance. [0, 20]: standing cars keep 1-5 m
    min_gap: float = bounded(2.0, 0.0, 20.0, "m")
    # [s] T, IDM safety time gap. [0.1, 10]: drivers keep 0.5-2 s, the paper 5 s; at 10 s a
    # lane passes at most ~360 veh/h (the 1e300 s passed nothing, without a word)
    tau: float = bounded(5.0, 0.1, 10.0, "s")
    # [-] IDM acceleration exponent (4 in Treiber's IDM). [0.5, 20]: the usual 1-10 with room
    delta: float = bounded(4.0, 0.5, 20.0)
    # [m] vehicle length (SUMO's passenger default). [1, 25]: a bicycle to an articulated bus
    length: float = bounded(5.0, 1.0, 25.0, "m")
    # --- the paper model only (driver.model = "paper") ---
    # [m] sensing range: leader and red light felt only this close. [0, 200]: the paper's
    # 5 m up to an attentive driver's view of the road ahead
    d_follow: float = bounded(5.0, 0.0, 200.0, "m")
    # [m] eps of the regularised gap term s*^2 / (s^2 + eps^2). [0, 10]: the paper's 1.6 m,
    # the scale of s0; 0 is the plain IDM term
    epsilon: float = bounded(1.6, 0.0, 10.0, "m")
    delta_v: DeltaV = DeltaV.PAPER  # paper | treiber: sign of Delta v in s*
    # not in the paper: a vehicle (AVs on a plan included) does not enter the box while a
    # vehicle of the crossing pair is still inside it (felt like a red line, within
    # d_follow). The paper's point vehicles clear the box within the amber; SUMO's, let go
    # by the amber rule from a standstill, need ~5 s. false: the paper's rule alone
    box_yield: bool = True
    # --- both worlds ---
    integration: Integration = Integration.EULER  # euler | ballistic (SUMO's step method)
    insertion: Insertion = Insertion.WORLD  # world | full | overlap

    def __post_init__(self) -> None:
        _validate(self, "driver")
        if self.emergency_decel < self.decel:
            _fail("driver.emergency_decel", self.emergency_decel, f">= driver.decel ({self.decel})")
        if self.paper and self.epsilon == 0 and self.min_gap == 0:
            _fail("driver.epsilon", self.epsilon, "> 0 when driver.min_gap = 0 with driver.model"
                  " = paper (the gap term is 0 / 0 at a standstill)")

    @property
    def paper(self) -> bool:
        """The paper's world: the loop commands every vehicle (speed mode 0)."""
        return self.model is DriverModel.PAPER

    @property
    def insertion_checks(self) -> str:
        """SUMO's ``insertionChecks`` value for every vehicle."""
        overlap = (self.insertion is Insertion.OVERLAP
                   or (self.insertion is Insertion.WORLD and self.paper))
        return "collision" if overlap else "all"
