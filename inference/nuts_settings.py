"""The settings of ``inference.diagnostics`` that need neither ArviZ nor a sampler: NUTS's
settings and the summaries' credible interval. The command line builds ``diagnose``'s options
from them without importing ArviZ, so ``bayes-home --help`` and every other command start fast."""

from dataclasses import dataclass, field

from models import PreferencePrior

__all__ = ["CHAIN_METHODS", "CI_PROB", "NutsConfig"]

# [choice] sequential by default: faster than vectorized here (NUTS trees differ between chains)
CHAIN_METHODS = ("sequential", "vectorized")
CI_PROB = 0.94  # [choice] credible interval of summaries and plots (ArviZ's former default)


@dataclass(frozen=True)
class NutsConfig:
    """NUTS settings: chains, kept draws and warm-up draws per chain, how chains run
    (``"sequential"`` or ``"vectorized"``), the step-size adaptation target, the deepest
    trajectory tree (at most 2**depth − 1 leapfrog steps per draw: numpyro's 10 by default; a
    smaller depth caps the cost of each draw for a quick look), a progress bar, and the
    preference prior of the model."""

    num_chains: int = 2
    num_draws: int = 500
    num_warmup: int = 500
    chain_method: str = "sequential"
    target_accept_prob: float = 0.8
    max_tree_depth: int = 10
    progress_bar: bool = False
    prior: PreferencePrior = field(default_factory=PreferencePrior)

    def __post_init__(self) -> None:
        for name in ("num_chains", "num_draws", "num_warmup", "max_tree_depth"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name}={value!r}: must be an integer >= 1")
        if self.chain_method not in CHAIN_METHODS:
            raise ValueError(
                f"chain_method={self.chain_method!r}: allowed {', '.join(CHAIN_METHODS)}"
            )
        if not 0 < self.target_accept_prob < 1:
            raise ValueError(
                f"target_accept_prob={self.target_accept_prob!r}: must lie strictly in (0, 1)"
            )
