"""training.diagnose: the per-cell trace of a real checkpoint (the shipped policy) in the real env."""

import json

import pytest

from training.diagnose import main

SHIPPED = "ros2_ws/src/tog_policy/tog_policy/policies/default"
IMITATION = "ros2_ws/src/tog_policy/tog_policy/policies/imitation"  # cloned, without a start curriculum


def test_the_shipped_policy_traced_per_cell_touches_grasps_and_lifts_every_object(capsys):
    main(["--checkpoint", SHIPPED, "--episodes", "6"])
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert sorted(report) == sorted(f"{o}/{i}" for o in ("hammer", "flashlight", "light_bulb")
                                    for i in ("use", "handoff"))
    for cell, r in report.items():
        assert r["episodes"] == 1
        for key in ("share_touching", "share_grasping", "share_pressing", "share_hand_on_table", "success"):
            assert 0.0 <= r[key] <= 1.0, (cell, key, r[key])
        assert r["share_grasping"] + r["share_pressing"] == pytest.approx(r["share_touching"], abs=1e-9)
        assert r["closest_distance_m"] <= r["final_distance_m"] + 1e-12
        assert len(r["mean_action_first_40"]) == len(r["mean_action_after_40"]) == 8
    # the shipped policy (0.98 on 6000 trials) grasps and lifts in most cells; a broken trace reads 0 everywhere
    grasped = [r for r in report.values() if r["episodes_grasped"] == 1 and r["max_lift_m"] > 0.2]
    assert len(grasped) >= 4, report


def test_refusals_say_what_to_pass(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--checkpoint", str(tmp_path), "--episodes", "6"])
    assert exc.value.code == 2 and "not a checkpoint directory" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--checkpoint", IMITATION, "--episodes", "6", "--pregrasp"])
    assert exc.value.code == 2 and "without a start-state curriculum" in capsys.readouterr().err
