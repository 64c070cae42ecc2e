"""The action-space geometry of a synergy (tog_synergy.action_geometry): the figures against the math."""

import numpy as np
import pytest

from tog_synergy.action_geometry import (
    FLEXION,
    LOWER_RAD,
    UPPER_RAD,
    action_space_geometry,
    human_posture_reach,
    main,
)
from tog_synergy.models import PCASynergy


class FoldedDecoder:
    """Every flexion joint at 1 - (a0 - 0.5)^2 / 2.25 of its range: closing with a0 up to a0 = 0.5,
    opening beyond it."""

    latent_dim = 2
    latent_low = np.array([-1.0, -1.0])
    latent_high = np.array([1.0, 1.0])

    def decode_numpy(self, z):
        z = np.asarray(z, float)
        unit = np.where(FLEXION, 1.0 - (z[:, :1] - 0.5) ** 2 / 2.25, 0.5)
        return LOWER_RAD + unit * (UPPER_RAD - LOWER_RAD)


def test_a_linear_synergy_closes_the_same_way_everywhere():
    mean = 0.5 * (LOWER_RAD + UPPER_RAD)
    comp = np.zeros((2, 16))
    comp[0, FLEXION] = 0.01 * (UPPER_RAD - LOWER_RAD)[FLEXION]  # 1 % of every range per latent unit
    comp[1, 0] = 0.1  # the second axis moves the thumb's abduction only
    model = PCASynergy(mean, comp, np.array([-20.0, -1.0]), np.array([20.0, 1.0]))
    g = action_space_geometry(model, points_per_axis=21)
    assert g["closure_gradient_consistency"] == 1.0 and g["closure_gradient_reversed"] == 0.0
    assert g["closure_gradient_coherence"] == pytest.approx(1.0)
    # a in [-1, 1] spans 40 latent units: 40 % of each range over 2 action units, 0.2 per unit
    assert g["closure_gradient_norm_median"] == pytest.approx(0.2, abs=1e-6)
    assert g["closure_gradient_at_centre"][1] == pytest.approx(0.0, abs=1e-9)
    assert g["posture_rad_per_action_median"][1] == pytest.approx(0.1, abs=1e-6)  # 0.2 rad over 2 units
    assert g["flexion_range"] == pytest.approx([0.3, 0.7], abs=1e-6)
    assert "share_near_human_0.15_rad_rmse" not in g


def test_a_folded_synergy_reverses_its_closing_direction():
    g = action_space_geometry(FoldedDecoder(), points_per_axis=41)
    # at the centre, raising a0 closes the hand; beyond a0 = 0.5 (a quarter of the box) it opens it
    assert g["closure_gradient_at_centre"][0] > 0 and g["closure_gradient_at_centre"][1] == pytest.approx(0.0)
    assert g["closure_gradient_consistency"] == pytest.approx(0.75, abs=0.03)
    assert g["closure_gradient_reversed"] == pytest.approx(0.25, abs=0.03)
    assert g["closure_gradient_coherence"] == pytest.approx(0.5, abs=0.06)  # 3/4 one way, 1/4 the other
    assert g["thumb_finger_flexion_corr"] == pytest.approx(1.0, abs=1e-6)


def test_a_flat_centre_has_no_direction_to_compare_with():
    class Flat(FoldedDecoder):
        def decode_numpy(self, z):
            return super().decode_numpy(np.asarray(z, float) + [0.5, 0.0])  # the fold's top at the centre

    g = action_space_geometry(Flat(), points_per_axis=41)
    assert g["closure_gradient_consistency"] is None and g["closure_gradient_reversed"] is None


def test_human_postures_near_the_box():
    mean = 0.5 * (LOWER_RAD + UPPER_RAD)
    comp = np.zeros((1, 16))
    comp[0, 5] = 1.0
    model = PCASynergy(mean, comp, np.array([-0.5]), np.array([0.5]))
    human = mean[None] + 0.0  # the box centre only
    g = action_space_geometry(model, points_per_axis=101, human_postures=human)
    # RMSE over 16 joints of a single-joint offset x is |x| / 4: within 0.10 rad when |x| < 0.4,
    # i.e. 80 % of the [-0.5, 0.5] range
    assert g["share_near_human_0.10_rad_rmse"] == pytest.approx(0.8, abs=0.02)
    assert g["share_near_human_0.25_rad_rmse"] == 1.0


def test_the_reach_of_a_box_to_each_cells_human_postures():
    """One joint moved by the synergy within [-0.5, 0.5] rad of the mean: a cell of postures on
    that line is reached exactly; a cell 0.8 rad off the mean on that joint is 0.3 rad beyond the
    box's end (RMSE 0.3 / 4); a cell off on another joint by 0.4 rad, 0.1 rad RMSE."""
    mean = 0.5 * (LOWER_RAD + UPPER_RAD)
    comp = np.zeros((1, 16))
    comp[0, 5] = 1.0
    model = PCASynergy(mean, comp, np.array([-0.5]), np.array([0.5]))
    on_line = mean + np.outer(np.linspace(-0.5, 0.5, 5), comp[0])
    beyond, aside = mean.copy(), mean.copy()
    beyond[5] += 0.8
    aside[7] += 0.4
    reach = human_posture_reach(model, {("hammer", "use"): on_line, ("hammer", "handoff"): beyond[None],
                                        ("light_bulb", "use"): aside[None]}, points_per_axis=101)
    assert list(reach) == ["hammer/handoff", "hammer/use", "light_bulb/use"]
    assert reach["hammer/use"]["p90"] == pytest.approx(0.0, abs=1e-9)
    assert reach["hammer/handoff"]["median"] == pytest.approx(0.3 / 4, abs=1e-6)
    assert reach["light_bulb/use"]["median"] == pytest.approx(0.4 / 4, abs=1e-6)


def test_the_cli_reports_every_committed_artifact(capsys):
    main(["--kinds", "pca", "--dims", "1", "2"])
    out = capsys.readouterr().out.strip().splitlines()
    assert out[0].startswith("| synergy |") and out[2].startswith("| pca_d1 |") and out[3].startswith("| pca_d2 |")
    import json

    rows = json.loads(out[-1])
    assert set(rows) == {"pca_d1", "pca_d2"} and rows["pca_d2"]["closure_gradient_consistency"] == 1.0
    assert set(rows["pca_d2"]["human_posture_reach"]) == {f"{o}/{i}" for o in ("flashlight", "hammer", "light_bulb")
                                                            for i in ("handoff", "use")}
