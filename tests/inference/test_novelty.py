"""New-occupant rules on synthetic episodes: known vs new, closest, and monotone scores."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, special, stats

from inference import (
    KS_ALPHA_LSTM,
    TAU_MANY_OCCUPANTS,
    TAU_TWO_OCCUPANTS,
    FilterConfig,
    bayes_rule,
    jsd_rule,
    ks_rule,
    moments_from_observations,
    moments_to_preferences,
)
from inference.divergences import ALGORITHM1_GRID_SIZE, ALGORITHM1_GRID_WIDTH
from models import Preferences, ReadingGrid
from tests.inference.conftest import sample_episode, student_t_predictive_then_update

N_STEPS = 120  # about 40 steps per activity, as in the home


def shifted(pool: Preferences, occupant: int, shift: float) -> Preferences:
    """A one-occupant pool: ``occupant`` with its temperature means moved by ``shift`` degC."""
    mean = pool.mean[occupant : occupant + 1].at[..., 0].add(shift)
    return Preferences(mean=mean, std=pool.std[occupant : occupant + 1])


def episode_summary(episode):
    moments = moments_from_observations(*episode)
    return moments_to_preferences(moments), moments.count


def test_tau_constants():
    assert (TAU_TWO_OCCUPANTS, TAU_MANY_OCCUPANTS) == (0.13, 0.20)


@pytest.mark.parametrize("seed", [0, 1])
def test_jsd_rule_known_and_new(pool_12d, seed):
    rng = np.random.default_rng(seed)
    known = sample_episode(rng, pool_12d, occupant=0, n_steps=N_STEPS)
    decision = jsd_rule(*episode_summary(known), pool_12d, tau=0.2)
    assert not bool(decision.is_new) and int(decision.closest) == 0
    stranger = shifted(pool_12d, 0, 6.0)
    new = sample_episode(rng, stranger, occupant=0, n_steps=N_STEPS)
    decision = jsd_rule(*episode_summary(new), pool_12d, tau=0.2)
    assert bool(decision.is_new)


def test_jsd_rule_empty_pool_and_active_slots(pool_12d):
    episode = sample_episode(np.random.default_rng(2), pool_12d, occupant=1, n_steps=N_STEPS)
    summary = episode_summary(episode)
    nobody = jsd_rule(*summary, pool_12d, active=jnp.array([False, False]))
    assert bool(nobody.is_new) and float(nobody.score) == np.inf
    only_zero = jsd_rule(*summary, pool_12d, active=jnp.array([True, False]))
    assert int(only_zero.closest) == 0


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_bayes_rule_known_and_new(pool_12d, likelihood):
    rng = np.random.default_rng(4)
    config = FilterConfig(likelihood=likelihood)
    for occupant in (0, 1):
        episode = sample_episode(rng, pool_12d, occupant=occupant, n_steps=N_STEPS)
        decision = bayes_rule(*episode, pool_12d, config=config)
        assert not bool(decision.is_new) and int(decision.closest) == occupant
    stranger = shifted(pool_12d, 1, -5.0)
    episode = sample_episode(rng, stranger, occupant=0, n_steps=N_STEPS)
    assert bool(bayes_rule(*episode, pool_12d, config=config).is_new)


def test_scores_grow_with_distance(pool_12d):
    """Episodes of occupant 0 moved further away score monotonically more "new" by both rules."""
    rng = np.random.default_rng(5)
    base = sample_episode(rng, pool_12d, occupant=0, n_steps=N_STEPS)
    activity, temperature, humidity, valid = base
    pool = shifted(pool_12d, 0, 0.0)  # occupant 0 alone
    jsd_scores, bayes_scores = [], []
    for shift in (0.0, 1.0, 2.0, 3.0, 5.0):
        episode = (activity, temperature + shift, humidity, valid)
        jsd_scores.append(float(jsd_rule(*episode_summary(episode), pool).score))
        bayes_scores.append(float(bayes_rule(*episode, pool).score))
    assert np.all(np.diff(jsd_scores) > 0)
    assert np.all(np.diff(bayes_scores) >= 0) and bayes_scores[-1] > 0.99 > 0.01 > bayes_scores[0]


def test_bayes_rule_prior_without_data(pool_12d):
    """With no valid observation the score is the CRP prior alpha / (n + alpha)."""
    empty = (np.zeros(4, np.int32), np.full(4, 22.0), np.full(4, 50.0), np.zeros(4, bool))
    decision = bayes_rule(*empty, pool_12d, concentration=2.0)
    assert float(decision.score) == pytest.approx(2.0 / 4.0, rel=1e-6)
    weighted = bayes_rule(
        *empty, pool_12d, concentration=1.0, counts_per_occupant=jnp.array([1, 8])
    )
    assert float(weighted.score) == pytest.approx(1.0 / 10.0, rel=1e-6)
    assert int(weighted.closest) == 1
    nobody = bayes_rule(*empty, pool_12d, active=jnp.array([False, False]))
    assert float(nobody.score) == pytest.approx(1.0) and bool(nobody.is_new)


def test_bayes_rule_threshold(pool_12d):
    empty = (np.zeros(4, np.int32), np.full(4, 22.0), np.full(4, 50.0), np.zeros(4, bool))
    assert bool(bayes_rule(*empty, pool_12d, threshold=0.2).is_new)
    assert not bool(bayes_rule(*empty, pool_12d, threshold=0.5).is_new)


# --- the neural baselines' KS rule -------------------------------------------------------------

KS_STEPS = 40  # embeddings per episode, about the valid steps of a home episode
KS_COMPONENTS = 16  # embedding components; the "steps" D and p are medians over them
HUGE = 1e6  # a value no embedding takes: it would decide every KS test it entered


def embedding_episodes(rng, centres, steps=KS_STEPS, components=KS_COMPONENTS):
    """(len(centres), steps, components) float32 embeddings, episode i ~ N(centres[i], 1)."""
    draws = [rng.normal(centre, 1.0, (steps, components)) for centre in centres]
    return np.stack(draws).astype(np.float32)


def all_kept(n_episodes, steps=KS_STEPS):
    return np.ones((n_episodes, steps), bool)


def asymptotic_ks(x, y):
    """scipy's exact D and the Kolmogorov (kstwobign) p-value at sqrt(n m / (n + m)) D."""
    statistic = stats.ks_2samp(x, y).statistic
    effective = len(x) * len(y) / (len(x) + len(y))
    return statistic, stats.kstwobign.sf(np.sqrt(effective) * statistic)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ks_rule_steps_known_and_new(seed):
    rng = np.random.default_rng(seed)
    pool = embedding_episodes(rng, [3.0, 0.0])  # entry 1 is the episode's occupant
    episode = embedding_episodes(rng, [0.0])[0]
    mask = np.ones(KS_STEPS, bool)
    known = ks_rule(episode, mask, pool, all_kept(2), KS_ALPHA_LSTM, samples="steps")
    assert not bool(known.is_new) and int(known.closest) == 1
    stranger = embedding_episodes(rng, [10.0])[0]
    new = ks_rule(stranger, mask, pool, all_kept(2), KS_ALPHA_LSTM, samples="steps")
    assert bool(new.is_new) and float(new.score) > -np.log10(KS_ALPHA_LSTM)
    assert float(new.score) > float(known.score)


@pytest.mark.parametrize("samples", ["steps", "components"])
def test_ks_rule_empty_pool_is_new(rng, samples):
    pool = embedding_episodes(rng, [0.0, 0.0])
    episode = pool[0]  # identical to a slot, but no slot holds an occupant
    decision = ks_rule(
        episode, np.ones(KS_STEPS, bool), pool, all_kept(2), active=np.zeros(2, bool),
        samples=samples,
    )  # fmt: skip
    assert bool(decision.is_new)
    assert float(decision.score) == pytest.approx(30.0)  # no p-value at all: the 1e-30 floor


def test_ks_rule_ignores_inactive_slots(rng):
    pool = embedding_episodes(rng, [0.0, 3.0])  # slot 0 matches the episode, slot 1 does not
    episode = embedding_episodes(rng, [0.0])[0]
    mask = np.ones(KS_STEPS, bool)
    both = ks_rule(episode, mask, pool, all_kept(2), active=np.array([True, True]))
    assert not bool(both.is_new) and int(both.closest) == 0
    without_match = ks_rule(episode, mask, pool, all_kept(2), active=np.array([False, True]))
    assert bool(without_match.is_new) and int(without_match.closest) == 1


def test_ks_rule_masked_steps_do_not_count(rng):
    pool = embedding_episodes(rng, [3.0, 0.0])
    episode = embedding_episodes(rng, [0.0])[0]
    mask = rng.random(KS_STEPS) < 0.7
    pool_mask = rng.random((2, KS_STEPS)) < 0.7
    reference = ks_rule(episode, mask, pool, pool_mask)
    assert not bool(reference.is_new) and int(reference.closest) == 1
    # the masked steps' values become huge, of opposite signs in the episode and the pool
    episode_huge = np.where(mask[:, None], episode, HUGE)
    pool_huge = np.where(pool_mask[..., None], pool, -HUGE)
    masked = ks_rule(episode_huge, mask, pool_huge, pool_mask)
    assert bool(masked.is_new) == bool(reference.is_new)
    assert int(masked.closest) == int(reference.closest)
    assert float(masked.score) == float(reference.score)  # the same kept values: the same numbers
    kept_only = ks_rule(episode[mask], np.ones(mask.sum(), bool), pool, pool_mask)
    assert float(kept_only.score) == float(reference.score)
    # without the masks the huge values enter both samples and every test rejects
    unmasked = ks_rule(episode_huge, np.ones(KS_STEPS, bool), pool_huge, all_kept(2))
    assert bool(unmasked.is_new)


def test_ks_rule_components_is_the_ks_test_of_the_last_kept_embedding(rng):
    components = 30  # one sample of 30 values per episode
    pool = embedding_episodes(rng, [0.6, 0.2], components=components)
    episode = embedding_episodes(rng, [0.0], components=components)[0]
    mask = np.arange(KS_STEPS) < KS_STEPS - 5  # the last 5 steps do not count
    pool_mask = np.stack([np.arange(KS_STEPS) < 20, np.ones(KS_STEPS, bool)])
    episode[KS_STEPS - 1] = HUGE  # the last step: would reject every test if it were used
    last_kept = [episode[KS_STEPS - 6], pool[0, 19], pool[1, KS_STEPS - 1]]
    references = [asymptotic_ks(last_kept[0], stored) for stored in last_kept[1:]]
    for entry, (_, p_value) in enumerate(references):
        alone = np.arange(2) == entry
        decision = ks_rule(episode, mask, pool, pool_mask, active=alone, samples="components")
        # p is a strictly decreasing function of D, so p agreeing pins D to scipy's value;
        # float32 series and log10: 1e-4 relative
        assert 10 ** -float(decision.score) == pytest.approx(p_value, rel=1e-4)
        assert bool(decision.is_new) == (p_value <= KS_ALPHA_LSTM)
    both = ks_rule(episode, mask, pool, pool_mask, samples="components")
    statistics = [statistic for statistic, _ in references]
    assert statistics[0] != statistics[1]  # a closest entry to find
    assert int(both.closest) == int(np.argmin(statistics))
    best = max(p_value for _, p_value in references)
    assert 10 ** -float(both.score) == pytest.approx(best, rel=1e-4)  # as above


def test_ks_rule_score_is_the_largest_p_value_of_the_active_entries(rng):
    pool = embedding_episodes(rng, [0.5, 0.3, 0.0])
    episode = embedding_episodes(rng, [0.0])[0]
    pool[2] = episode  # slot 2 would give p = 1, but it is inactive
    active = np.array([True, True, False])
    decision = ks_rule(episode, np.ones(KS_STEPS, bool), pool, all_kept(3), active=active)
    medians = []  # per entry: (median D, median p) over the components, as scipy computes them
    for stored in pool:
        per_component = [asymptotic_ks(episode[:, c], stored[:, c]) for c in range(KS_COMPONENTS)]
        medians.append(np.median(per_component, axis=0))
    statistic, p_value = np.array(medians).T
    assert p_value[2] == 1.0 and p_value[:2].max() < 0.99  # the inactive slot would win
    expected = -np.log10(p_value[:2].max())
    assert float(decision.score) == pytest.approx(expected, rel=1e-4)  # float32 series and log10
    assert int(decision.closest) == int(np.argmin(statistic[:2]))
    assert bool(decision.is_new) == (p_value[:2].max() <= KS_ALPHA_LSTM)


def test_ks_rule_rejects_an_unknown_sample_kind(rng):
    pool = embedding_episodes(rng, [0.0])
    with pytest.raises(ValueError, match=r"samples = 'last' is not allowed.*'steps'.*'components'"):
        ks_rule(pool[0], np.ones(KS_STEPS, bool), pool, all_kept(1), samples="last")


HOME_GRID = ReadingGrid(low=(15.0, 30.0), high=(29.0, 70.0), step=(1.0, 5.0))


def on_home_grid(episode):
    """The episode's readings rounded to HOME_GRID and clipped to its ends."""
    activity, temperature, humidity, valid = episode
    temperature = np.clip(np.round(temperature), 15.0, 29.0).astype(np.float32)
    humidity = np.clip(5.0 * np.round(humidity / 5.0), 30.0, 70.0).astype(np.float32)
    return activity, temperature, humidity, valid


@pytest.mark.parametrize("likelihood", ["plugin", "conjugate"])
def test_bayes_rule_on_a_grid_known_and_new(pool_12d, likelihood):
    rng = np.random.default_rng(4)
    config = FilterConfig(likelihood=likelihood, grid=HOME_GRID)
    for occupant in (0, 1):
        episode = on_home_grid(sample_episode(rng, pool_12d, occupant=occupant, n_steps=N_STEPS))
        decision = bayes_rule(*episode, pool_12d, config=config)
        assert not bool(decision.is_new) and int(decision.closest) == occupant
    stranger = shifted(pool_12d, 1, -5.0)
    episode = on_home_grid(sample_episode(rng, stranger, occupant=0, n_steps=N_STEPS))
    assert bool(bayes_rule(*episode, pool_12d, config=config).is_new)


def test_bayes_rule_fresh_evidence_on_a_grid_equals_sequential_student_t_cells(pool_12d):
    """With an empty pool, log P(new) - log P(known) is the fresh occupant's evidence minus the
    known's; both from scipy: sequential Student-t cells of the prior NIG updated one reading at
    a time (the fresh occupant) against the known entry's Gaussian cells."""
    episode = on_home_grid(sample_episode(np.random.default_rng(8), pool_12d, 0, n_steps=30))
    config = FilterConfig(grid=HOME_GRID)
    one = Preferences(pool_12d.mean[:1], pool_12d.std[:1])
    score = float(bayes_rule(*episode, one, config=config).score)
    loc, kappa, alpha, beta = (
        np.array(np.broadcast_to(p, (3, 2)), float) for p in config.prior.nig()
    )
    fresh = known = 0.0
    activity, temperature, humidity, valid = episode
    for k, t, h, ok in zip(activity, temperature, humidity, valid, strict=True):
        for v, x in enumerate((float(t), float(h))):
            if not ok:
                continue
            low, high, step = HOME_GRID.low[v], HOME_GRID.high[v], HOME_GRID.step[v]
            lower = -np.inf if x - step / 2 <= low else x - step / 2
            upper = np.inf if x + step / 2 >= high else x + step / 2
            law = student_t_predictive_then_update((loc, kappa, alpha, beta), (k, v), x)
            fresh += np.log(law.cdf(upper) - law.cdf(lower))
            normal = stats.norm(float(one.mean[0, k, v]), float(one.std[0, k, v]))
            known += np.log(normal.cdf(upper) - normal.cdf(lower))
    # CRP prior with one episode seen and concentration 1: P(new) = P(known) = 1/2
    expected = 1.0 / (1.0 + np.exp(known - fresh))
    # float32 sums of ~60 log cell probabilities against float64 scipy
    assert score == pytest.approx(expected, abs=1e-4)


# --- the rules' options and edges against scipy (found by mutation testing, make mutants) -----

# An episode's summary against two pool entries; activity 1 has no valid reading, so only
# activities 0 and 2 count. NumPy, not JAX, arrays: a JAX array made at import starts XLA's
# threads in mutmut's forkserver, whose forks then deadlock (make mutants).
EPISODE_SUMMARY = Preferences(
    mean=np.array([[25.0, 46.0], [20.0, 40.0], [22.5, 50.0]], np.float32),
    std=np.array([[1.5, 6.0], [1.0, 1.0], [0.6, 3.0]], np.float32),
)
EPISODE_COUNTS = np.array([12, 0, 9], np.int32)


def scipy_js(law_a, law_b, grid_variable=None):
    """Jensen-Shannon divergence (natural log) of two scipy normals: by adaptive quadrature, or
    of their cell probabilities on ``HOME_GRID``'s variable ``grid_variable`` (ends censored)."""
    if grid_variable is not None:
        low, high, step = (
            getattr(HOME_GRID, name)[grid_variable] for name in ("low", "high", "step")
        )
        points = np.arange(low, high + step / 2, step)
        edges = np.concatenate([[-np.inf], points[:-1] + step / 2, [np.inf]])
        p, q = np.diff(law_a.cdf(edges)), np.diff(law_b.cdf(edges))
        m = (p + q) / 2
        return 0.5 * (special.rel_entr(p, m).sum() + special.rel_entr(q, m).sum())

    def integrand(x):
        p, q = law_a.pdf(x), law_b.pdf(x)
        m = (p + q) / 2
        return 0.5 * ((p * np.log(p / m) if p > 0 else 0.0) + (q * np.log(q / m) if q > 0 else 0.0))

    low = min(law_a.ppf(1e-12), law_b.ppf(1e-12))
    high = max(law_a.isf(1e-12), law_b.isf(1e-12))
    return integrate.quad(integrand, low, high, limit=200, points=[law_a.mean(), law_b.mean()])[0]


@pytest.mark.parametrize(
    ("method", "combine", "amplification", "grid"),
    [("gaussian", "max", 2.0, None), ("algorithm1", "mean", 1.5, HOME_GRID)],
)
def test_jsd_rule_options_against_scipy(pool_12d, method, combine, amplification, grid):
    """Each option reaches the divergence: amplification * sqrt(JS) per observed (activity,
    variable), combined over them by ``combine``, the smallest over the pool."""
    per_entry = []
    for entry in range(2):
        cells = [
            amplification
            * np.sqrt(
                scipy_js(
                    stats.norm(float(EPISODE_SUMMARY.mean[k, v]), float(EPISODE_SUMMARY.std[k, v])),
                    stats.norm(float(pool_12d.mean[entry, k, v]), float(pool_12d.std[entry, k, v])),
                    None if grid is None else v,
                )
            )
            for k in (0, 2)  # the observed activities
            for v in range(2)
        ]
        per_entry.append(max(cells) if combine == "max" else np.mean(cells))
    decision = jsd_rule(
        EPISODE_SUMMARY, EPISODE_COUNTS, pool_12d, tau=0.5, method=method, combine=combine,
        amplification=amplification, grid=grid,
    )  # fmt: skip
    # float32 sums of 64-4096 terms against float64 quadrature; sqrt(JS) with JS > 0.01
    assert float(decision.score) == pytest.approx(min(per_entry), abs=1e-5)
    assert int(decision.closest) == int(np.argmin(per_entry))
    assert bool(decision.is_new) == (min(per_entry) > 0.5)


def test_jsd_rule_is_new_only_strictly_above_tau(pool_12d):
    """ "New if the smallest divergence exceeds tau": at tau equal to it, known."""
    score = float(jsd_rule(EPISODE_SUMMARY, EPISODE_COUNTS, pool_12d).score)
    assert not bool(jsd_rule(EPISODE_SUMMARY, EPISODE_COUNTS, pool_12d, tau=score).is_new)
    lower = float(np.nextafter(np.float32(score), np.float32(0.0)))
    assert bool(jsd_rule(EPISODE_SUMMARY, EPISODE_COUNTS, pool_12d, tau=lower).is_new)


def test_bayes_rule_default_prior_and_strict_threshold(pool_12d):
    """Default concentration 1, both occupants seen once, no valid reading: P(new) = 1 / 3; and
    ``is_new`` is P(new) strictly above ``threshold``."""
    empty = (np.zeros(4, np.int32), np.full(4, 22.0), np.full(4, 50.0), np.zeros(4, bool))
    decision = bayes_rule(*empty, pool_12d)
    assert float(decision.score) == pytest.approx(1.0 / 3.0, rel=1e-6)  # float32 exp and log
    score = float(decision.score)
    assert not bool(bayes_rule(*empty, pool_12d, threshold=score).is_new)
    lower = float(np.nextafter(np.float32(score), np.float32(0.0)))
    assert bool(bayes_rule(*empty, pool_12d, threshold=lower).is_new)


def scipy_log_evidence(episode, laws, grid=None, nig=None):
    """log p(episode) from scipy, one reading at a time: under fixed normals ``laws[row][v]``, or
    (``nig`` = loc, kappa, alpha, beta arrays (rows, 2)) under the Student-t predictive of a NIG
    updated with each reading as an exact value. A row per activity, or one for all (4d);
    on ``grid`` a reading scores its cell's probability (ends censored)."""
    activity, temperature, humidity, valid = episode
    if nig is not None:
        loc, kappa, alpha, beta = (np.array(part, float) for part in nig)
    rows = len(laws) if nig is None else loc.shape[0]
    total = 0.0
    for k, t, h, ok in zip(activity, temperature, humidity, valid, strict=True):
        if not ok:
            continue
        row = k if rows > 1 else 0
        for v, x in enumerate((float(t), float(h))):
            if nig is None:
                law = laws[row][v]
            else:
                law = student_t_predictive_then_update((loc, kappa, alpha, beta), (row, v), x)
            if grid is None:
                total += law.logpdf(x)
            else:
                low, high, step = grid.low[v], grid.high[v], grid.step[v]
                lower = -np.inf if x - step / 2 <= low else x - step / 2
                upper = np.inf if x + step / 2 >= high else x + step / 2
                total += np.log(law.cdf(upper) - law.cdf(lower))
    return total


def prior_nig(config, rows):
    """``config.prior.nig()`` as float64 arrays (rows, 2): loc, kappa, alpha, beta."""
    return [np.array(np.broadcast_to(p, (rows, 2)), float) for p in config.prior.nig()]


def entry_nig(config, mean, std, rows):
    """The NIG of a pool entry: ``config.prior.nig()`` updated with ``pseudo_count`` readings of
    that mean and population sd (sd floored by ``config.floor``)."""
    loc0, kappa0, alpha0, beta0 = prior_nig(config, rows)
    count = config.pseudo_count
    std = np.maximum(std, config.floor)
    kappa = kappa0 + count
    loc = (kappa0 * loc0 + count * mean) / kappa
    beta = beta0 + count * std**2 / 2 + kappa0 * count * (mean - loc0) ** 2 / (2 * kappa)
    return loc, kappa, alpha0 + count / 2, beta


@pytest.mark.parametrize(
    ("case", "config"),
    [
        ("12d conjugate", FilterConfig(likelihood="conjugate", pseudo_count=6.0)),
        ("12d plug-in, grid, an sd below the floor", FilterConfig(grid=HOME_GRID)),
        ("4d plug-in", FilterConfig()),
    ],
)
def test_bayes_rule_log_odds_equal_scipy_evidences(pool_12d, case, config):
    """One known occupant, seen once, concentration 1: log P(new | e) - log P(known | e) is the
    fresh occupant's log evidence (the prior NIG's sequential Student-t predictives) minus the
    known's (its normals, floored by ``config.floor``, or its NIG's predictives), both scipy."""
    rows = 1 if case.startswith("4d") else 3
    mean = np.asarray(pool_12d.mean[0, :rows], float)
    std = np.asarray(pool_12d.std[0, :rows], float)
    if "floor" in case:
        std[0, 1] = 0.6  # humidity of activity 0: below STD_FLOOR's 1 %RH, kept on a grid
    one = Preferences(jnp.asarray(mean[None], jnp.float32), jnp.asarray(std[None], jnp.float32))
    episode = sample_episode(np.random.default_rng(9), one, 0, n_steps=30)
    if config.grid is not None:
        episode = on_home_grid(episode)
    episode = (episode[0], episode[1] + 0.7, episode[2], episode[3])  # 0.7 degC warmer than it
    score = float(bayes_rule(*episode, one, config=config).score)
    fresh = scipy_log_evidence(episode, None, config.grid, prior_nig(config, rows))
    if config.likelihood == "conjugate":
        known = scipy_log_evidence(episode, None, config.grid, entry_nig(config, mean, std, rows))
    else:
        floored = np.maximum(std, config.floor)
        laws = [[stats.norm(mean[k, v], floored[k, v]) for v in range(2)] for k in range(rows)]
        known = scipy_log_evidence(episode, laws, config.grid)
    # P(new) neither underflows nor rounds to 1 in float32: its log odds can be measured
    assert -80.0 < fresh - known < 12.0
    # float32 sums of ~50 log densities or cell probabilities against float64 scipy
    assert np.log(score) - np.log1p(-score) == pytest.approx(fresh - known, abs=2e-3)


def test_ks_rule_components_with_only_the_first_step_kept(rng):
    """The last kept step is step 0 when it is the only one kept (episode and stored entry)."""
    components = 30
    pool = embedding_episodes(rng, [0.4], components=components)
    episode = embedding_episodes(rng, [0.0], components=components)[0]
    first_only = np.arange(KS_STEPS) == 0
    episode[1:] = HUGE  # steps not kept: would reject the test if one were used
    pool[0, 1:] = -HUGE
    decision = ks_rule(episode, first_only, pool, first_only[None], samples="components")
    _, p_value = asymptotic_ks(episode[0], pool[0, 0])
    assert 10 ** -float(decision.score) == pytest.approx(p_value, rel=1e-4)  # as above


@pytest.mark.parametrize("samples", ["steps", "components"])
def test_ks_rule_p_at_alpha_is_new(rng, samples):
    """ "p <= alpha means a different occupant": an episode identical to its stored one has
    p = 1, so it is known below alpha = 1 and new at alpha = 1."""
    pool = embedding_episodes(rng, [0.0])
    kept = np.ones(KS_STEPS, bool)
    known = ks_rule(pool[0], kept, pool, all_kept(1), alpha=0.999, samples=samples)
    assert float(known.score) == 0.0 and not bool(known.is_new)  # -log10 p = 0: p = 1
    assert bool(ks_rule(pool[0], kept, pool, all_kept(1), alpha=1.0, samples=samples).is_new)


# --- mutation testing of novelty.py alone (issue 16) ----------------------------------------------

# One activity, two pool entries. The episode's sds (0.006 degC, 0.05 %RH) are narrower than the
# step of Algorithm 1's grid (512 points over +/- 6 sds of both, about 0.02 degC and 0.19 %RH
# here), so its discretised JS is off the exact one by about 1e-3: the two methods can be told
# apart. NumPy arrays (see EPISODE_SUMMARY).
NARROW_EPISODE = Preferences(
    mean=np.array([[22.0, 50.0]], np.float32), std=np.array([[0.006, 0.05]], np.float32)
)
NARROW_COUNTS = np.array([7], np.int32)
WIDE_POOL = Preferences(
    mean=np.array([[[22.3, 48.0]], [[21.0, 55.0]]], np.float32),
    std=np.array([[[1.0, 8.0]], [[1.5, 6.0]]], np.float32),
)


def numpy_algorithm1(law_a, law_b):
    """The paper's Algorithm 1 in NumPy: sqrt of the discrete JS (natural log) of both densities
    on ALGORITHM1_GRID_SIZE evenly spaced points over mean -/+ ALGORITHM1_GRID_WIDTH sd of both,
    each normalised to sum to 1."""
    width = ALGORITHM1_GRID_WIDTH
    low = min(law_a.mean() - width * law_a.std(), law_b.mean() - width * law_b.std())
    high = max(law_a.mean() + width * law_a.std(), law_b.mean() + width * law_b.std())
    points = np.linspace(low, high, ALGORITHM1_GRID_SIZE)
    p, q = law_a.pdf(points), law_b.pdf(points)
    p, q = p / p.sum(), q / q.sum()
    m = (p + q) / 2
    return np.sqrt(0.5 * (special.rel_entr(p, m).sum() + special.rel_entr(q, m).sum()))


def test_jsd_rule_default_is_algorithm1_and_gaussian_is_the_exact_js():
    """The default (Algorithm 1, mean over the observed cells, amplification 1) matches a NumPy
    Algorithm 1, and ``method="gaussian"`` the exact JS by scipy quadrature, on an episode where
    the two differ: the method reaches the divergence."""
    laws = [
        [
            (
                stats.norm(float(NARROW_EPISODE.mean[0, v]), float(NARROW_EPISODE.std[0, v])),
                stats.norm(float(WIDE_POOL.mean[entry, 0, v]), float(WIDE_POOL.std[entry, 0, v])),
            )
            for v in range(2)
        ]
        for entry in range(2)
    ]
    algorithm1 = [np.mean([numpy_algorithm1(*pair) for pair in cells]) for cells in laws]
    exact = [np.mean([np.sqrt(scipy_js(*pair)) for pair in cells]) for cells in laws]
    # the case separates the methods: 8e-4 apart, 80 times the tolerance below
    assert abs(min(algorithm1) - min(exact)) > 5e-4
    default = jsd_rule(NARROW_EPISODE, NARROW_COUNTS, WIDE_POOL)
    gaussian = jsd_rule(NARROW_EPISODE, NARROW_COUNTS, WIDE_POOL, method="gaussian")
    # float32 grids and sums against float64 NumPy and quadrature (measured within 2e-7)
    assert float(default.score) == pytest.approx(min(algorithm1), abs=1e-5)
    assert float(gaussian.score) == pytest.approx(min(exact), abs=1e-5)
    assert int(default.closest) == int(np.argmin(algorithm1))
    assert int(gaussian.closest) == int(np.argmin(exact))


def closest_of(rule, pool_12d):
    """``closest`` of one rule's decision on a small case of its own."""
    if rule == "jsd":
        return jsd_rule(EPISODE_SUMMARY, EPISODE_COUNTS, pool_12d).closest
    if rule == "bayes":
        empty = (np.zeros(4, np.int32), np.full(4, 22.0), np.full(4, 50.0), np.zeros(4, bool))
        return bayes_rule(*empty, pool_12d).closest
    pool = embedding_episodes(np.random.default_rng(3), [3.0, 0.0])
    return ks_rule(pool[1], np.ones(KS_STEPS, bool), pool, all_kept(2)).closest


@pytest.mark.parametrize("rule", ["jsd", "bayes", "ks"])
def test_every_rule_returns_its_closest_occupant_as_int32(pool_12d, rule):
    """``closest`` is an int32 occupant index (NoveltyDecision), not a float holding an integer
    value (``astype(None)`` would give float32)."""
    assert closest_of(rule, pool_12d).dtype == jnp.int32
