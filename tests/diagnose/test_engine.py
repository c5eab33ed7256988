"""The diagnosis engine on a toy model whose answer is known.

The toy's summaries are Gaussian: a baseline mean, plus for each effect a fixed direction
(the same physics at every segment, scaled by the segment) times a response that is
linear in the effect's coordinate, plus noise fixed by the seed (common random numbers).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from datas.diagnose.effects import EFFECTS
from datas.diagnose.engine import EngineConfig, _fit_scale, expected_max, huber, run_diagnosis
from datas.diagnose.report import explanation, result_json, write_diagnosis_report

SEGMENTS = (15.0, 30.0, 45.0)
N_STATS = 12


class Toy:
    def __init__(self, seed: int = 0, effects: tuple[str, ...] = tuple(EFFECTS)) -> None:
        rng = np.random.default_rng(seed)
        self.keys = [f"{s:g}m/ch{i % 4}/stat{i}" for s in SEGMENTS for i in range(N_STATS)]
        self.base = rng.normal(0, 5, len(self.keys))
        self.scale = np.repeat([1.0, 1.5, 2.0], N_STATS)
        # distinct physics: orthonormal directions (scaled to unit variance per statistic)
        q, _ = np.linalg.qr(rng.normal(0, 1, (N_STATS, len(effects))))
        self.directions = {e: q[:, i] * np.sqrt(N_STATS) for i, e in enumerate(effects)}
        self.calls = 0

    def mean(self, settings) -> np.ndarray:
        m = self.base.copy()
        for eid, params in settings.items():
            spec = EFFECTS[eid]
            a = spec.coordinate_of(params[spec.primary])
            # 3 sigma of response per step: a clear effect
            m += 3.0 * (a / spec.step) * np.tile(self.directions[eid], 3) * self.scale
        return m

    def summaries(self, settings, seeds):
        self.calls += len(seeds)
        out = []
        for seed in seeds:
            noise = np.random.default_rng(seed).normal(0, 1, len(self.keys))
            out.append(pd.Series(self.mean(settings) + noise, index=self.keys))
        return out

    def segment_of(self, key: str) -> float:
        return float(key.split("/")[0][:-1])


CFG = EngineConfig(seeds=12, signature_seeds=6)


def _recording(toy: Toy, settings, seed: int = 99, fudge: bool = False) -> pd.Series:
    r = toy.summaries(settings, [seed])[0]
    if fudge:  # a mismatch in one segment only: no physics transfers it
        r.iloc[:N_STATS] += np.random.default_rng(5).normal(0, 6, N_STATS)
    return r


def test_a_baseline_recording_is_consistent():
    toy = Toy()
    res = run_diagnosis(_recording(toy, {}), toy, CFG)
    assert res.verdict == "consistent"
    assert res.chosen == [] and res.loss <= res.threshold


@pytest.mark.parametrize(
    "effect_id, a_steps",
    [
        ("vertical_gusts", 1.5),
        ("drag_coefficient", -0.8),
        ("tension_time_offset", 2.0),
        ("lateral_forcing", 1.2),
    ],
)
def test_a_hidden_effect_is_named_and_fitted(effect_id, a_steps):
    toy = Toy()
    spec = EFFECTS[effect_id]
    truth = spec.params(a_steps * spec.step)
    res = run_diagnosis(_recording(toy, {effect_id: truth}), toy, CFG)
    assert res.verdict == "mismatch"
    assert res.candidates[0].effect == effect_id
    assert [c.effect for c in res.chosen] == [effect_id]
    fitted = res.chosen[0].params[spec.primary]
    base = spec.baseline
    assert abs(fitted - truth[spec.primary]) <= 0.25 * abs(truth[spec.primary] - base)
    assert res.fit["after"] < 0.5 * res.fit["before"]
    assert res.fit["heldout_after"] < res.fit["heldout_before"]
    folds = res.fit["heldout_folds"][effect_id]
    assert [f["segment_m"] for f in folds] == list(SEGMENTS)
    assert all(f["after"] < 0.95 * f["before"] for f in folds)
    assert res.mismatches and all(abs(m.z) > CFG.z_flag for m in res.mismatches)
    # one effect explains it: the search for another stops, and the report says why
    (left,) = res.left
    assert left["round"] == 2 and not left["more"]
    assert left["loss"]["value"] == pytest.approx(res.fit["after"])
    text = explanation(res)
    assert "What the model then leaves does not call for another effect: loss " in text
    assert f"loss {left['loss']['value']:.0f} (threshold {left['loss']['threshold']:.0f})" in text


def test_two_effects_at_once_are_both_found():
    toy = Toy()
    g, d = EFFECTS["vertical_gusts"], EFFECTS["added_mass"]
    settings = {g.id: g.params(2.0 * g.step), d.id: d.params(1.5 * d.step)}
    res = run_diagnosis(_recording(toy, settings), toy, CFG)
    assert sorted(c.effect for c in res.chosen) == ["added_mass", "vertical_gusts"]


def test_a_fudge_in_one_segment_is_not_chosen():
    toy = Toy()
    res = run_diagnosis(_recording(toy, {}, fudge=True), toy, CFG)
    assert res.verdict == "mismatch"
    assert res.chosen == []
    assert {m.segment_m for m in res.mismatches} == {15.0}


def test_a_second_effect_that_two_segments_show_and_the_third_refutes_is_not_chosen(tmp_path):
    """Gusts everywhere, and added mass in the 15 m and 30 m segments with 0.4 of it at
    45 m: fitted on the first two, the 45 m segment, left out, is predicted worse. A first
    effect may miss one segment (the detection found a mismatch it answers); a second one
    fits what the first left, and must improve every segment left out (the rule before,
    two of three, chose the added mass)."""
    toy = Toy()
    g, am = EFFECTS["vertical_gusts"], EFFECTS["added_mass"]
    gusts = {g.id: g.params(2.0 * g.step)}
    r = _recording(toy, gusts)
    both = _recording(toy, {**gusts, am.id: am.params(1.5 * am.step)})
    r += (both - r) * np.repeat([1.0, 1.0, 0.4], N_STATS)  # same seed: the effect alone
    res = run_diagnosis(r, toy, CFG)
    assert [c.effect for c in res.chosen] == ["vertical_gusts"]
    folds = {h: (b - a) / b for h, (b, a) in res.heldout[am.id].items()}
    assert folds[15.0] > 0.05 and folds[30.0] > 0.05 and folds[45.0] < 0.05
    # the record of what was fitted says why
    outcome = {(c["round"], c["effect"]): c["outcome"] for c in res.considered}
    assert outcome[(1, "vertical_gusts")] == "chosen"
    assert outcome[(2, "added_mass")] == "held-out"
    am_2 = next(c for c in res.considered if c["effect"] == "added_mass" and c["round"] == 2)
    assert am_2["heldout_gains"][45.0] == pytest.approx(folds[45.0])
    files = write_diagnosis_report(res, tmp_path)
    md = files["md"].read_text()
    row = next(line for line in md.splitlines() if line.startswith("| 2 | added_mass |"))
    assert f"45 m {100 * folds[45.0]:+.0f} %" in row and row.endswith("| held-out |")
    assert (
        "Added mass (C_a = " in explanation(res)
        and ") was also fitted, beside the chosen, but not chosen: it does not predict every "
        "segment left out of its fit better."
        in explanation(res)
    )
    page = files["html"].read_text()  # the same tables in the HTML report
    assert "<caption>Effects fitted, and why each was or was not chosen</caption>" in page
    assert "<td>added_mass</td>" in page and "<td>held-out</td>" in page
    assert "<caption>Candidate effects, ranked</caption>" in page


def test_a_fit_never_takes_the_shear_exponent_below_zero():
    """A recording that asks for less shear than there is: the fit stops at m = 0 (the
    simulator refuses a negative exponent), from the flight's own baseline exponent."""
    spec = EFFECTS["wind_shear"]
    assert spec.bounds(0.11) == pytest.approx((-0.11, 0.4))
    assert spec.bounds(0.30) == pytest.approx(spec.a_bounds)
    toy = Toy()
    res = run_diagnosis(
        _recording(toy, {spec.id: {"m": spec.baseline - 2.5 * spec.step}}),
        toy,
        CFG,
        baselines={spec.id: spec.baseline},  # the toy's own
    )
    shear = next(c for c in res.candidates if c.effect == spec.id)
    assert shear.params["m"] >= 0.0
    assert shear.params["m"] == pytest.approx(0.0, abs=1e-3)  # unbounded: 0.11 - 0.15
    assert all(c.params["m"] >= 0.0 for c in res.chosen if c.effect == spec.id)


def test_the_scale_search_finds_the_deep_valley_of_the_capped_loss():
    """Nine statistics want a = 10 and two want a = 65; past the cap the loss is flat, so a
    line search from the box's golden-section points settles in the shallow valley at 65."""
    rng = np.random.default_rng(1)
    s = np.r_[np.ones(9), np.ones(2), np.zeros(200)]
    z = np.r_[np.full(9, 10.0), np.full(2, 65.0), rng.normal(size=200)]
    a, loss = _fit_scale(z, s, 3.0, (0.0, 100.0))
    assert a == pytest.approx(10.0, abs=1e-3)
    assert loss == pytest.approx(float(np.sum(huber(z - 10.0 * s, 3.0))))
    assert loss < float(np.sum(huber(z - 65.0 * s, 3.0))) - 100.0


class ToyWithConditions(Toy):
    """Each seed also draws its flight's conditions, which move every statistic along the
    drag direction at once (a sampling error of the 10 m wind shifts the whole mean
    geometry): the statistics are correlated, not independent."""

    def summaries(self, settings, seeds):
        out = super().summaries(settings, seeds)
        d = np.tile(self.directions["drag_coefficient"], 3) * self.scale
        for s, seed in zip(out, seeds, strict=True):
            s += 1.5 * np.random.default_rng([seed, 7]).normal() * d  # 0.5 step of drag
        return out


def test_the_stated_uncertainty_covers_the_scatter_of_correlated_conditions():
    """The fitted drag of flights that differ only in their conditions' draw scatters by
    0.5 step (0.05 in C_D); the stated uncertainty must say so, not the 0.01 that treating
    the 36 statistics as independent gives."""
    toy = ToyWithConditions()
    spec = EFFECTS["drag_coefficient"]
    truth = spec.params(-3.0 * spec.step)["C_D"]
    fitted, stated = [], []
    for seed in range(200, 212):
        res = run_diagnosis(_recording(toy, {spec.id: {"C_D": truth}}, seed), toy, CFG)
        (c,) = [c for c in res.chosen if c.effect == spec.id]
        fitted.append(c.params["C_D"])
        stated.append(c.uncertainty["C_D"])
    scatter = float(np.std(fitted, ddof=1))
    assert 0.03 < scatter < 0.08  # the toy's 0.05
    assert 0.5 * scatter < float(np.median(stated)) < 2.0 * scatter
    assert sum(abs(f - truth) <= 2.5 * u for f, u in zip(fitted, stated, strict=True)) >= 10


class ToyBending(Toy):
    """The gusts' response bends over as a log band power does: 6 log(1 + a / 2 steps)
    sigma, 3 sigma per step at a = 0 but 6.6 sigma (not 12) at four steps."""

    def mean(self, settings) -> np.ndarray:
        rest = {k: v for k, v in settings.items() if k != "vertical_gusts"}
        m = super().mean(rest)
        if "vertical_gusts" in settings:
            spec = EFFECTS["vertical_gusts"]
            a = spec.coordinate_of(settings["vertical_gusts"]["sigma_w"]) / spec.step
            d = np.tile(self.directions["vertical_gusts"], 3) * self.scale
            m += 6.0 * np.log1p(max(a, -0.99) / 2.0) * d
        return m


def test_the_refinement_follows_a_bending_response_to_its_answer():
    """Sixteen steps of gusts move the statistics 13 sigma, not 48: the secant from a = 0
    overestimates the slope of a response that bends over, and two refinements along it
    stopped at 11.3 steps (29 % short); the chords between the simulated points, three
    times, reached 14.9, extrapolated beyond the last point simulated (13.1) along a chord
    that bends less than the response; one more ensemble there reaches 15.4."""
    toy = ToyBending()
    spec = EFFECTS["vertical_gusts"]
    truth = spec.params(16.0 * spec.step)
    res = run_diagnosis(_recording(toy, {spec.id: truth}), toy, CFG)
    (c,) = res.chosen
    assert c.effect == spec.id
    steps = spec.coordinate_of(c.params["sigma_w"]) / spec.step
    assert steps == pytest.approx(16.0, rel=0.05)
    assert res.fit["after"] < 0.1 * res.fit["before"]


def test_a_further_effect_must_stand_out_of_its_own_uncertainty():
    """Gusts and 1.5 steps of added mass: the further effect fitted is many of its stated
    uncertainties from its baseline and is chosen; asked for more standard errors than its
    fit has, it is not, though every segment left out is still predicted better (on another
    program's flights an intensity ratio of 1.13 +- 0.10 came beside a tether stiffness,
    every fold 8-15 % better)."""
    toy = Toy()
    g, am = EFFECTS["vertical_gusts"], EFFECTS["added_mass"]
    r = _recording(toy, {g.id: g.params(2.0 * g.step), am.id: am.params(1.5 * am.step)})
    res = run_diagnosis(r, toy, CFG)
    first, further = res.chosen
    spec = EFFECTS[further.effect]
    p = spec.primary
    z = abs(spec.coordinate_of(further.params[p])) / abs(
        spec.coordinate_of(further.params[p] + further.uncertainty[p])
        - spec.coordinate_of(further.params[p])
    )
    assert z > CFG.min_further_z
    strict = run_diagnosis(r, toy, replace(CFG, min_further_z=1.5 * z))
    assert [c.effect for c in strict.chosen] == [first.effect]
    assert all((b - a) / b > 0.05 for b, a in strict.heldout[further.effect].values())
    rec = {c["effect"]: c for c in res.considered if c["outcome"] == "chosen"}
    assert set(rec) == {first.effect, further.effect}
    assert rec[first.effect]["change_z"] > CFG.min_first_z  # asked of the first too
    assert rec[further.effect]["change_z"] == pytest.approx(z, rel=0.02)
    why = [c["outcome"] for c in strict.considered if c["effect"] == further.effect]
    assert why[-1] == "change within its uncertainty"


class ToyWithStrongConditions(ToyWithConditions):
    """Conditions that scatter the mean geometry by two steps of drag: the drag signature
    explains hundreds of a baseline member's loss, as the U10 and m draws make the drag,
    shear and turbulence signatures do on real flights."""

    #: the members' draws can be shifted, as the simulator's can (one sd)
    conditions = [{"conditions": {"strong": 1.0}}]

    def summaries(self, settings, seeds):
        settings = dict(settings)
        shift = settings.pop("conditions", {}).get("strong", 0.0)
        out = super().summaries(settings, seeds)
        d = np.tile(self.directions["drag_coefficient"], 3) * self.scale
        for s, seed in zip(out, seeds, strict=True):
            s += 6.0 * (np.random.default_rng([seed, 8]).normal() + shift) * d
        return out


def test_a_first_effect_within_its_uncertainty_of_its_baseline_is_not_chosen():
    """A flight the baseline explains, but with its conditions 1.5 of their sampling errors
    out (the tower's m 0.077 for 0.11) and three statistics that no effect moves far out
    (another program's latitude): the whole-flight tests find the mismatch and drag,
    which the conditions move, predicts every segment left out better, but it moves C_D by
    less than two of its stated uncertainties, so it is not chosen (on 5 of these 6 flights
    it was, without the rule). The other toys' first effects are all chosen with it."""
    toy = ToyWithStrongConditions()
    idx = [3, N_STATS + 7, 2 * N_STATS + 11]
    named, said = 0, 0
    for seed in range(300, 306):
        r = toy.summaries({"conditions": {"strong": 1.5}}, [seed])[0]
        r.iloc[idx] += 7.0 * toy.scale[idx]
        res = run_diagnosis(r, toy, CFG)
        assert res.verdict == "mismatch" and res.chosen == []
        first = [c for c in res.considered if c["round"] == 1]
        small = [c for c in first if c["outcome"] == "change within its uncertainty"]
        assert all(c["change_z"] < CFG.min_first_z for c in small)
        said += bool(small) and "no candidate effect is supported" in explanation(res)
        named += bool(run_diagnosis(r, toy, replace(CFG, min_first_z=0.0)).chosen)
    assert named >= 4
    assert said >= 4


def test_a_signature_no_condition_shares_is_judged_against_its_own_null():
    """A small wandering direction (0.6 step: 1.8 sigma a statistic along its own
    direction) hides under the conditions' scatter of the drag signature, which sets the
    threshold of any signature; judged against its own null it is found, and baseline
    flights stay consistent (the family-wise 1 % of the effect-by-effect test)."""
    toy = ToyWithStrongConditions()
    spec = EFFECTS["wind_direction_meander"]
    false = [
        seed
        for seed in range(200, 230)
        if run_diagnosis(_recording(toy, {}, seed), toy, CFG).verdict != "consistent"
    ]
    assert len(false) <= 1
    named, wrong, said = 0, [], 0
    for seed in range(200, 215):
        res = run_diagnosis(
            _recording(toy, {spec.id: spec.params(0.6 * spec.step)}, seed), toy, CFG
        )
        # the threshold of any signature is the conditions' (drag's): it never fires here
        assert res.tests["signature"]["value"] < res.tests["signature"]["threshold"]
        chosen = [c.effect for c in res.chosen]
        named += chosen == [spec.id]
        wrong += [e for e in chosen if e != spec.id]
        if chosen and res.loss <= res.threshold:  # the report says which test found it
            said += "moved together" in explanation(res)
    assert named >= 10
    assert wrong == []
    assert said >= 3


def test_an_exact_test_of_the_recording_alone_decides_where_the_others_find_nothing():
    """The vanes' F test for a wandering direction needs no ensemble: below the family-wise
    level it makes a mismatch the others miss, and its effect is fitted first (and kept
    where it predicts the segments left out); above it, or for an effect the diagnosis
    does not consider, nothing changes."""
    toy = ToyWithStrongConditions()
    spec = EFFECTS["wind_direction_meander"]
    alpha = CFG.effect_alpha / len(CFG.effects)
    missed, named, wrong = 0, 0, []
    for seed in range(200, 215):
        rec = _recording(toy, {spec.id: spec.params(0.3 * spec.step)}, seed)
        if run_diagnosis(rec, toy, CFG).verdict != "consistent":
            continue  # too small for the ensemble's tests, mostly
        missed += 1
        res = run_diagnosis(rec, toy, CFG, exact={spec.id: 0.2 * alpha})
        assert res.verdict == "mismatch" and res.found_by_exact == spec.id
        assert res.found_by_direction is None
        assert res.tests["exact"]["value"] > res.tests["exact"]["threshold"]
        chosen = [c.effect for c in res.chosen]
        named += chosen == [spec.id]
        wrong += [e for e in chosen if e != spec.id]
        if chosen:
            assert "vanes' own disagreement" in explanation(res)
        for exact in ({spec.id: 5.0 * alpha}, {"not_an_effect": 1e-9}):
            again = run_diagnosis(rec, toy, CFG, exact=exact)
            assert again.verdict == "consistent" and again.found_by_exact is None
    assert missed >= 10
    assert named >= 5
    assert wrong == []


class NoisierToy(Toy):
    """Gusts that also make a quarter of the statistics noisier as they move them (as they
    do the quadrature coherency of tension and heave): those statistics' spread grows from
    1 to 1 + 3 a/step, and their mean moves 3 sigma more per step."""

    def summaries(self, settings, seeds):
        self.calls += len(seeds)
        spec = EFFECTS["vertical_gusts"]
        gusts = settings.get("vertical_gusts")
        a = spec.coordinate_of(gusts["sigma_w"]) / spec.step if gusts else 0.0
        sd = np.ones(len(self.keys))
        sd[::4] = 1 + 3 * a
        m = self.mean(settings)
        m[::4] += 9.0 * a
        out = []
        for seed in seeds:
            noise = np.random.default_rng(seed).normal(0, 1, len(self.keys))
            out.append(pd.Series(m + sd * noise, index=self.keys))
        return out


def test_two_step_weights_fit_an_effect_that_makes_statistics_noisier_more_closely():
    """Weighed by the baseline's spread, the statistics the effect makes noisier count as
    if they were still sharp; weighed by the spread at the first estimate they do not:
    over 12 recordings the RMS error of sigma_w falls by a third or more (measured: 0.025
    to 0.012 of the truth)."""
    spec = EFFECTS["vertical_gusts"]
    truth = spec.params(1.5 * spec.step)["sigma_w"]
    rms = {}
    for two_step in (False, True):
        errors = []
        for k in range(12):
            toy = NoisierToy()
            r = toy.summaries({"vertical_gusts": spec.params(1.5 * spec.step)}, [500 + k])[0]
            res = run_diagnosis(r, toy, replace(CFG, two_step_weights=two_step))
            named = [c.effect for c in res.chosen]
            # (weighed by the baseline's spread, one of the 12 adds a C_D of 0.574)
            assert named == ["vertical_gusts"] if two_step else named[0] == "vertical_gusts"
            errors.append(res.chosen[0].params["sigma_w"] / truth - 1)
        rms[two_step] = float(np.sqrt(np.mean(np.square(errors))))
    assert rms[True] < 0.67 * rms[False], rms


class ToyWithLengthScale(Toy):
    """Gusts whose length scale L_w also moves the statistics: per unit of ln(L_w / 20 m),
    2 sigma along a direction 0.8 of which is the gusts' own (so a fit holding L_w at
    20 m takes part of the change for sigma_w)."""

    def mean(self, settings) -> np.ndarray:
        m = super().mean(settings)
        gusts = settings.get("vertical_gusts")
        if gusts:
            rng = np.random.default_rng(77)
            other = rng.normal(0, 1, N_STATS)
            g = self.directions["vertical_gusts"]
            other -= g * (other @ g) / (g @ g)
            other *= np.linalg.norm(g) / np.linalg.norm(other)
            d = 0.8 * g + 0.6 * other
            m += 2.0 * np.log(gusts["L_w"] / 20.0) * np.tile(d, 3) * self.scale
        return m


def test_the_stated_uncertainty_allows_for_the_length_scale_the_fit_holds():
    """A recording with L_w = 35 m, fitted with L_w held at 20 m: sigma_w comes out high,
    by more than its own sampling error; the stated uncertainty, with L_w marginalised over
    10-40 m, covers the truth, and the fit's answers at the range's ends bracket it."""
    spec = EFFECTS["vertical_gusts"]
    truth = {"vertical_gusts": {**spec.params(2.0 * spec.step), "L_w": 35.0}}
    sigma_w = truth["vertical_gusts"]["sigma_w"]
    for seed in (501, 502):
        toy = ToyWithLengthScale()
        res = run_diagnosis(toy.summaries(truth, [seed])[0], toy, CFG)
        (c,) = [c for c in res.chosen if c.effect == "vertical_gusts"]
        fitted, u = c.params["sigma_w"], c.uncertainty["sigma_w"]
        assert c.params["L_w"] == 20.0
        lo_end, hi_end = c.held["L_w"]["primary"]  # the fit at L_w 10 and 40 m
        assert fitted - sigma_w > 0.03, (fitted, sigma_w)  # held at 20 m: biased high
        assert hi_end < sigma_w < lo_end or abs(hi_end - sigma_w) < 0.5 * (fitted - sigma_w)
        assert abs(fitted - sigma_w) <= 2 * u, (fitted, u, sigma_w)
        assert res.simulations > 0


class ToyWithWeakAddedMass(Toy):
    """Added mass moves the statistics 0.6 sigma a step, not 3: its whole range (5 steps)
    is 3 sigma, so a recording beyond it is a mismatch of moderate size."""

    def mean(self, settings) -> np.ndarray:
        m = super().mean({k: v for k, v in settings.items() if k != "added_mass"})
        if "added_mass" in settings:
            spec = EFFECTS["added_mass"]
            a = spec.coordinate_of(settings["added_mass"]["C_a"])
            m += 0.6 * (a / spec.step) * np.tile(self.directions["added_mass"], 3) * self.scale
        return m


def test_a_fit_that_stops_at_the_end_of_its_range_is_no_estimate_and_not_chosen():
    """Gusts, and added mass at C_a 3.5 where its plausible range ends at 2.5: the fit of
    added mass stops at 2.5 and would lower the loss, but a value at the end of the range
    says only that the data want more than the effect can give. It is reported as such
    and not chosen; the gusts are."""
    toy = ToyWithWeakAddedMass()
    g, d = EFFECTS["vertical_gusts"], EFFECTS["added_mass"]
    settings = {g.id: g.params(2.0 * g.step), d.id: d.params(3.0)}
    assert settings[d.id]["C_a"] > d.value(d.a_bounds[1])  # beyond the range
    res = run_diagnosis(_recording(toy, settings), toy, CFG)
    assert [c.effect for c in res.chosen] == ["vertical_gusts"]
    assert res.at_range_end["added_mass"]["C_a"] == pytest.approx(2.5, abs=0.03)
    assert "range end" in [c["outcome"] for c in res.considered if c["effect"] == "added_mass"]
    text = explanation(res)
    assert (
        "Added mass was fitted too, but its fit stopped at the end of its plausible range "
        "(C_a = 2.5)" in text
    )
    # within the range the same effect is chosen (the rule takes only the end)
    inside = {g.id: g.params(2.0 * g.step), d.id: d.params(1.5)}
    res_in = run_diagnosis(_recording(toy, inside), toy, CFG)
    assert sorted(c.effect for c in res_in.chosen) == ["added_mass", "vertical_gusts"]
    assert res_in.at_range_end == {}
    assert not res_in.stopped_at_range_end


def test_an_effect_at_the_end_of_its_range_alone_leaves_the_mismatch_unexplained():
    """Only added mass, beyond its range: nothing is chosen, and the report says both that
    its fit stopped at the end and that no candidate explains the mismatch."""
    toy = ToyWithWeakAddedMass()
    d = EFFECTS["added_mass"]
    res = run_diagnosis(_recording(toy, {d.id: d.params(4.0)}), toy, CFG)
    assert res.verdict == "mismatch" and res.chosen == []
    assert set(res.at_range_end) == {"added_mass"}
    text = explanation(res)
    assert "Added mass was fitted, but its fit stopped at the end" in text
    assert "None of the candidate effects explains the mismatch" in text
    assert res.stopped_at_range_end and "no further effect is chosen" in text
    doc = result_json(res)
    assert [e["effect"] for e in doc["at_range_end"]] == ["added_mass"]
    assert doc["fit"]["stopped_at_range_end"] is True and doc["chosen"] == []
    # the JSON's record of what was fitted: plain JSON, every fold, the reason
    considered = json.loads(json.dumps(doc["considered"], allow_nan=False))
    am = [c for c in considered if c["effect"] == "added_mass"]
    assert am and all(c["outcome"] == "range end" for c in am)
    assert sorted(f["segment_m"] for f in am[0]["heldout_gains"]) == [15.0, 30.0, 45.0]


def test_the_null_s_largest_is_that_of_a_fixed_number_of_members():
    """The expected largest of k of the null's members, whatever their number: all subsets
    of size k enumerated give the same; k = n is the sample's largest, k = 1 its mean."""
    from itertools import combinations

    x = np.random.default_rng(3).gamma(2.0, 50.0, size=12)
    for k in (1, 3, 8, 12):
        brute = np.mean([max(c) for c in combinations(x, k)])
        assert expected_max(x, k) == pytest.approx(brute, rel=1e-12)
    assert expected_max(x, 12) == max(x) and expected_max(x, 40) == max(x)
    assert expected_max(x, 1) == pytest.approx(np.mean(x))
    assert expected_max([1.0, 2.0, 3.0, 4.0], 2) == pytest.approx(20.0 / 6.0)


def test_further_effects_not_chosen_are_listed_together_by_reason():
    from types import SimpleNamespace

    from datas.diagnose.report import _further

    def rec(effect, params, outcome, round_=2):
        return {"round": round_, "effect": effect, "params": params, "outcome": outcome}

    res = SimpleNamespace(
        considered=[
            rec("vertical_gusts", {"sigma_w": 0.8}, "chosen", 1),
            rec("wind_shear", {"m": 0.0931}, "held-out"),
            rec("turbulence_intensity", {"ratio": 0.966}, "held-out"),
            rec("added_mass", {"C_a": 0.7}, "bic"),
            rec("drag_coefficient", {"C_D": 0.6}, "another explains more"),
        ],
        left=[],
        held_explains=None,
    )
    assert _further(res) == (
        "Wind shear (m = 0.0931) and turbulence intensity (ratio = 0.966) were also fitted, "
        "beside the chosen, but not chosen: none of them predicts every segment left out of "
        "its fit better. Added mass (C_a = 0.7) was also fitted, beside the chosen, but not "
        "chosen: what it explains does not pay for a parameter more."
    )


class ToyLengthScaleLikeLateral(Toy):
    """Gusts whose length scale moves the statistics, per unit of ln(L_w / 20 m), 4 sigma
    along a direction 0.8 of which is lateral forcing's and the rest no effect's: held at
    20 m, a recording at L_w 12 m leaves a residual that lateral forcing mostly explains
    (every segment left out predicted better, its change 9 stated uncertainties)."""

    def mean(self, settings) -> np.ndarray:
        m = super().mean(settings)
        gusts = settings.get("vertical_gusts")
        if gusts:
            q = np.column_stack(list(self.directions.values())) / np.sqrt(N_STATS)
            other = np.random.default_rng(78).normal(0, 1, N_STATS)
            other -= q @ (q.T @ other)  # clear of every effect's direction
            other *= np.sqrt(N_STATS) / np.linalg.norm(other)
            d = 0.8 * self.directions["lateral_forcing"] + 0.6 * other
            m += 4.0 * np.log(gusts["L_w"] / 20.0) * np.tile(d, 3) * self.scale
        return m


@pytest.mark.parametrize("seed", [601, 602])
def test_a_further_effect_that_a_held_parameter_explains_as_well_is_not_chosen(seed):
    """Gusts at L_w 12 m, fitted with L_w held at 20 m: what is left, lateral forcing takes
    up in part (every segment left out predicted better), but L_w freed over its range takes
    up all of it, for the same parameter more; so only the gusts are chosen, and the report
    says where the freed L_w would lie."""
    g = EFFECTS["vertical_gusts"]
    truth = {g.id: {**g.params(2.0 * g.step), "L_w": 12.0}}
    toy = ToyLengthScaleLikeLateral()
    res = run_diagnosis(toy.summaries(truth, [seed])[0], toy, CFG)
    assert [c.effect for c in res.chosen] == [g.id]
    h = res.held_explains
    assert h is not None and (h["effect"], h["param"], h["further"]) == (
        g.id,
        "L_w",
        "lateral_forcing",
    )
    assert h["loss"] <= h["further_loss"]
    assert 12.0 / 1.3 < h["value"] < 12.0 * 1.3
    lateral = [c for c in res.considered if c["effect"] == "lateral_forcing" and c["round"] == 2]
    assert lateral and lateral[0]["outcome"] == "a held parameter explains as much"
    text = explanation(res)
    assert "The L_w of vertical gusts is held at 20; freed over its plausible range" in text
    assert result_json(res)["fit"]["held_explains"]["further"] == "lateral_forcing"


def test_a_real_further_effect_beside_gusts_is_chosen_though_their_length_scale_is_held():
    """The same toy with L_w at its held 20 m and lateral forcing at gain 2: freeing L_w
    explains little of what the gusts leave, so lateral forcing is chosen beside them."""
    g, lat = EFFECTS["vertical_gusts"], EFFECTS["lateral_forcing"]
    truth = {g.id: g.params(2.0 * g.step), lat.id: lat.params(1.0)}
    toy = ToyLengthScaleLikeLateral()
    res = run_diagnosis(toy.summaries(truth, [603])[0], toy, CFG)
    assert sorted(c.effect for c in res.chosen) == [lat.id, g.id]
    assert res.held_explains is None
