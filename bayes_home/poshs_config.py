"""Settings of the POSHS (SPEC §5): the paper's values are the defaults, every choice marked."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from bayes_home.config import HomeConfig, check_types, reject
from bayes_home.shs import PRESS_SAVING, WRONG_MOVE_COST, check_acting, press_threshold
from inference.filter import FilterConfig
from inference.novelty import TAU_TWO_OCCUPANTS
from models.preferences import REPRESENTATIONS

__all__ = ["READINGS", "RULES", "PoshsConfig"]

RULES = ("jsd", "bayes")
READINGS = ("grid", "continuous")


@dataclass(frozen=True)
class PoshsConfig:
    """Settings of the POSHS (SPEC §5); the paper's values are the defaults."""

    capacity: int = 8  # pool slots: the static shape of the pool (known occupants at most)
    representation: str = "12d"  # "12d": per activity; "4d": activity ignored
    rule: str = "jsd"  # new-occupant rule: "jsd" (paper) or "bayes"
    tau: float = TAU_TWO_OCCUPANTS  # SPEC §5: τ_JSD = 0.13 (2 occupants), 0.20 (more)
    bayes_threshold: float = 0.5  # "bayes": new when P(new | episode) exceeds this
    concentration: float = 1.0  # "bayes": Chinese-restaurant prior weight of a new occupant
    learning_rate: float = 0.05  # SPEC §5: α = 0.05 (paper)
    discount: float = 0.98  # SPEC §5: γ = 0.98 (paper)
    epsilon_min: float = 0.005  # SPEC §5: ε decays exponentially to 0.005 (paper)
    # [choice] ε at test. The paper keeps 0.005; any random SHS action on a valid step moves TH
    # within the occupant's band, where it stays, and shifts its readings for the rest of the
    # episode, so a test measures the greedy POSHS.
    test_epsilon: float = 0.0
    epsilon_decay: float = 5.0  # [choice] ε_x = max(ε_min, exp(−5 x / training episodes))
    moving_average: float = 0.5  # SPEC §5: m = 0.5 (paper's Algorithm 4)
    amplification: float = 1.0  # Algorithm 1's amplification factor [choice]
    combine: str = "mean"  # [choice] how per-activity divergences become one number
    shadow_training: bool = True  # SPEC §4 [choice]: training actions scored, not applied
    # [choice] How the SHS acts (``bayes_home.poshs``): "expected_gain" presses the button the
    # occupant most probably presses (belief-weighted) when that probability exceeds
    # ``press_threshold``; "gates" (the earlier rule) acts on Q_net when ``belief_threshold`` and
    # ``action_margin`` below are met.
    acting: str = "expected_gain"
    # [choice] What pressing a button for the occupant saves them, and what a wrong press costs
    # them (reward units; ``bayes_home.shs.PRESS_SAVING``, ``WRONG_MOVE_COST``): threshold 1/2.
    press_saving: float = PRESS_SAVING
    wrong_move_cost: float = WRONG_MOVE_COST
    # [choice] Dirichlet prior weight of each entry's press probabilities at an (activity, T, H),
    # spread evenly over the 5 actions: 1 (Perks's prior, 1/5 pseudo-press per action), so one
    # press of a button and no other makes pressing it pay ((1 + 0.2) / (1 + 1) > 1/2). Trained
    # occupants do one thing per state: the trained pools' counts are more probable under 1 than
    # under Laplace's 5 (one pseudo-press per action, 4 presses needed) in every pool of Table 2's
    # seeds (shs.press_log_evidence; README, "Smart homes that act", with what each gives).
    press_prior: float = 1.0
    # [choice] "gates": an applied SHS acts only when its belief in one entry is at least this;
    # otherwise `none`. Acting on a split belief moves TH the way one occupant would, the other
    # occupant (indifferent to humidity, content anywhere in its band) stays there, and its
    # readings then look like someone else's (the paper's occupants). 0 = always act (the paper).
    belief_threshold: float = 0.9
    # [choice] "gates": ... and only when its Q-values say the occupant is sure to press that
    # button: Q_net(a) − Q_net(none) ≥ action_margin (``bayes_home.shs.action_margin_met``;
    # 0.8 = the occupant presses it ≥ 90 % of the time). A move the occupant would not have made
    # leaves it at a TH off its usual path, where the paper's frozen occupant is untrained
    # (measured: seed 4, N = 4, one wrong decH → reward 8 instead of 281). −1 = no such check.
    action_margin: float = 0.8
    # [choice] Once the occupant undoes an SHS move in an episode, the SHS stops acting in it:
    # an SHS sure of the wrong occupant would otherwise fight it until the timer.
    yield_on_override: bool = True
    # [choice] Whether the test phase goes on learning (pool and Q updates). Off: the test
    # measures the POSHS as trained, and no test episode can create an unmapped pool entry.
    learn_at_test: bool = False
    # [choice] How the belief, the new-occupant rules and Algorithm 1 read the home's TH: "grid"
    # (each reading is a point of the home's grid, scored by the probability of its cell; no std
    # floor needed) or "continuous" (Gaussian densities, the paper). ``filter.grid``, if set, wins.
    readings: str = "grid"
    filter: FilterConfig = field(default_factory=FilterConfig)

    def __post_init__(self) -> None:
        def fail(name, allowed):
            reject("poshs", name, getattr(self, name), allowed)

        check_types("poshs", self)
        if not (isinstance(self.capacity, int) and self.capacity >= 1):
            fail("capacity", "a whole number of pool slots ≥ 1")
        if self.representation not in REPRESENTATIONS:
            fail("representation", f"one of {sorted(REPRESENTATIONS)}")
        if self.rule not in RULES:
            fail("rule", f"one of {RULES}")
        if self.combine not in ("mean", "max"):
            fail("combine", "'mean' or 'max'")
        if not (math.isfinite(self.tau) and self.tau > 0):
            fail("tau", "a positive divergence threshold")
        if not 0 < self.bayes_threshold < 1:
            fail("bayes_threshold", "a probability in (0, 1)")
        if not self.concentration > 0:
            fail("concentration", "a positive prior weight")
        if not 0 < self.learning_rate <= 1:
            fail("learning_rate", "a value in (0, 1]")
        if not 0 <= self.discount < 1:
            fail("discount", "a discount in [0, 1)")
        for name in ("epsilon_min", "test_epsilon"):
            if not 0 <= getattr(self, name) <= 1:
                fail(name, "a probability in [0, 1]")
        if not 0 <= self.belief_threshold <= 1:
            fail("belief_threshold", "a probability in [0, 1]")
        if not -1 <= self.action_margin <= 1:
            fail("action_margin", "a difference of probabilities in [−1, 1] (−1: no check)")
        check_acting("poshs", self)
        if not (math.isfinite(self.press_prior) and self.press_prior > 0):
            fail("press_prior", "a positive prior weight")
        if not 0 <= self.moving_average <= 1:
            fail("moving_average", "a weight in [0, 1]")
        if self.readings not in READINGS:
            fail("readings", f"one of {READINGS}")

    def for_home(self, home: HomeConfig) -> PoshsConfig:
        """These settings with the filter reading ``home``'s grid when ``readings == "grid"``."""
        if self.readings == "continuous" or self.filter.grid is not None:
            return self
        grid = home.grid.reading_grid()
        return dataclasses.replace(self, filter=dataclasses.replace(self.filter, grid=grid))

    @property
    def press_threshold(self) -> float:
        """The press probability above which "expected_gain" applies an action."""
        return press_threshold(self.press_saving, self.wrong_move_cost)

    @property
    def n_activities(self) -> int:
        return REPRESENTATIONS[self.representation]
