"""A sponge other than the default one, from a single press to the robot's trajectory."""

import json

import numpy as np
import pytest
import torch

from sponge.cli import main
from sponge.exceptions import InputError
from sponge.model.heightmap import REACH, patch_batch
from sponge.model.nets import NetConfig, build_net
from sponge.sim.sponge_body import SpongeSpec
from sponge.sim.validation import grid_cloud

SMALL = (0.07, 0.05, 0.015)


def test_a_sponge_of_another_size_is_meshed_and_held_like_the_default_one():
    assert SpongeSpec.of_size(SpongeSpec().size) == SpongeSpec()
    small, large = SpongeSpec.of_size(SMALL, young=1e4), SpongeSpec.of_size((0.15, 0.1, 0.03))
    assert small.young == 1e4 and small.size == SMALL
    for sponge in (small, large):
        assert np.all(sponge.spacing <= SpongeSpec().spacing + 1e-12)  # at least the default's resolution
        assert np.all(sponge.spacing > 0.6 * SpongeSpec().spacing)
        assert np.all(np.asarray(sponge.pad_size) <= np.asarray(sponge.size[:2]) / 1.4)
    assert large.pad_size == SpongeSpec().pad_size  # a larger sponge keeps the 4 x 4 cm pad
    for bad in ((0.1, 0.05), (0.1, -0.05, 0.02), (0.1, np.nan, 0.02), (2.0, 0.5, 0.02)):
        with pytest.raises(InputError, match="size"):
            SpongeSpec.of_size(bad)


def test_the_local_model_scores_the_reach_of_its_sponge():
    config = NetConfig()
    assert config.for_sponge(SpongeSpec().size) == config  # the bundled model's settings for the default sponge
    large = config.for_sponge((0.15, 0.1, 0.03))
    assert large.reach[:2] == pytest.approx((REACH[0] + 0.019, REACH[1] + 0.011))
    assert large.grid % 2 == 1 and large.grid * large.cell / 2 >= large.reach[0] + 0.0145 - 1e-9
    small = config.for_sponge(SMALL)
    assert small.grid < config.grid and small.reach[0] < REACH[0]
    # Points flagged for scoring are those inside the reach: more for the larger sponge, on a flat plate.
    cloud = grid_cloud(0.0, step=0.004)
    centre = cloud.nearest([0, 0, 0])
    flags = {}
    for name, c in (("small", small), ("default", config), ("large", large)):
        feats, mask, _ = patch_batch(cloud.points, cloud.normals, [centre], [0.0], c.grid * c.cell / 2, c.reach)
        x, y = feats[0, mask[0], 0], feats[0, mask[0], 1]
        flagged = feats[0, mask[0], 6] > 0.5
        assert np.array_equal(flagged, (np.abs(x) < c.reach[0]) & (np.abs(y) < c.reach[1]))
        flags[name] = int(flagged.sum())
        logits = build_net(c)(torch.from_numpy(feats), torch.from_numpy(mask))  # the net takes its grid
        assert logits.shape == mask.shape and torch.all(logits[torch.from_numpy(~mask)] <= -30)
    assert flags["small"] < flags["default"] < flags["large"]


def _press_area(capsys, *extra) -> float:
    assert main(["press", "--dish", "plate", "--at", "0,0,0", "--yaw", "0", "--points", "1024", "--json", *extra]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["converged"]
    return result["contact_area_cm2"]


def test_own_sponge_from_a_press_to_the_robot(capsys, tmp_path):
    size = ",".join(map(str, SMALL))
    # The physics: on a flat floor the small sponge touches about its own, smaller footprint.
    default_area, small_area = _press_area(capsys), _press_area(capsys, "--sponge-size", size)
    ratio = np.prod(SMALL[:2]) / np.prod(SpongeSpec().size[:2])  # 0.40
    assert 0.6 * ratio < small_area / default_area < 1.5 * ratio
    # A dataset of that sponge, and a model trained on it.
    data = tmp_path / "small.h5"
    generate = ["generate", "--dishes", "plate:1", "--presses", "10", "--points", "512", "--out", str(data), "--quiet"]
    assert main([*generate, "--sponge-size", size]) == 0
    capsys.readouterr()
    assert main(["dataset", "info", str(data), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["settings"]["sponge"]["size"] == list(SMALL)
    before = data.read_bytes()
    assert main(generate) == 2  # resuming it with the default sponge is refused, the file kept
    assert "other settings" in capsys.readouterr().err and data.read_bytes() == before
    model = tmp_path / "model"
    assert main(["train", "--data", str(data), "--arch", "local", "--out", str(model), "--epochs", "2"]) == 0
    card = json.loads((model / "card.json").read_text())
    assert card["sponge"]["size"] == list(SMALL) and card["net"]["grid"] < NetConfig().grid
    # The bundled model's weights start a model of this sponge far ahead of random ones.
    tuned = tmp_path / "tuned"
    assert main(["train", "--data", str(data), "--arch", "local", "--out", str(tuned), "--epochs", "1",
                 "--init", "default"]) == 0
    tuned_card = json.loads((tuned / "card.json").read_text())
    assert tuned_card["sponge"] == card["sponge"] and tuned_card["net"]["grid"] == card["net"]["grid"]
    assert tuned_card["history"][0]["val_f1"] > max(0.5, card["history"][0]["val_f1"])  # 0.89 against 0.0
    assert main(["evaluate-model", "--data", str(data), "--model", "default"]) == 2  # another sponge's model
    assert "trained for a sponge" in capsys.readouterr().err
    # Plans made with the model press with its sponge; the robot holds it one thickness off the hand.
    plan = tmp_path / "plan"
    assert main(["plan", "--dish", "plate", "--points", "512", "--centres", "24", "--target", "0.5",
                 "--model", str(tuned), "--out", str(plan)]) == 0
    record = json.loads((plan / "plan.json").read_text())
    assert record["sponge"]["size"] == list(SMALL) and record["waypoints"]
    capsys.readouterr()
    assert main(["execute", "--plan", str(plan / "plan.json"), "--json"]) == 0  # the physics presses it
    executed = json.loads(capsys.readouterr().out)
    assert executed["coverage"] > 0.3 and executed["failed_presses"] == 0
    robot = tmp_path / "robot"
    assert main(["export", "--plan", str(plan / "plan.json"), "--robot", "panda", "--object-pose",
                 "0.5,0,0.1,0,0,0,1", "--out", str(robot)]) == 0
    assert json.loads((robot / "trajectory.json").read_text())["tool_offset_m"] == SMALL[2]
