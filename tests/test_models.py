import json
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from conftest import random_upward_normal

from sponge.cli import main
from sponge.data import dataset_file
from sponge.data.generate import GenerateConfig, generate
from sponge.data.jobs import TRAIN, parse_dish_spec
from sponge.exceptions import InputError
from sponge.model.base import contact_metrics
from sponge.model.evaluate import evaluate, yaw_after_transform
from sponge.model.heightmap import (HEIGHT_SCALE, TURN_SIGN, _conv, bilinear_upsample, canonical_mirror,
                                    conv_of_concatenated, patch_batch, patch_tree)
from sponge.model.nets import LearnedContact, NetConfig, build_net, load_model
from sponge.model.paper_pointnet import PaperPointNet
from sponge.model.rigid import RigidFootprint
from sponge.model.train import CHECKPOINT, cloud_spacing, contact_kept_subsample, mirrored, train
from sponge.perception.camera import PointCloud
from sponge.sim.frames import tool_rotation
from sponge.sim.sponge_body import SpongeSpec
from sponge.sim.validation import grid_cloud


def test_metrics_on_a_known_case():
    truth = np.array([[1, 1, 0, 0, 1]], bool)
    pred = np.array([[1, 0, 1, 0, 1]], bool)
    m = contact_metrics(pred, truth)
    assert m["precision"] == pytest.approx(2 / 3) and m["recall"] == pytest.approx(2 / 3)
    assert m["f1"] == pytest.approx(2 / 3) and m["iou"] == pytest.approx(0.5)


def test_rigid_footprint_on_a_flat_plate_is_the_rectangle():
    cloud = grid_cloud(0.0, step=0.0037)  # no point exactly on the rectangle's edge
    centre = cloud.nearest([0, 0, 0])
    maps = RigidFootprint().predict_maps(cloud, [centre, centre], [0.0, np.pi / 2])
    length, width = SpongeSpec().size[:2]
    x, y = (cloud.points[:, :2] - cloud.points[centre, :2]).T
    assert np.array_equal(maps[0], (np.abs(x) <= length / 2) & (np.abs(y) <= width / 2))
    assert np.array_equal(maps[1], (np.abs(y) <= length / 2) & (np.abs(x) <= width / 2))


def test_bundled_model_holds_up_on_dishes_of_no_training_family():
    # data/unseen_v1.h5: a wok, a soup plate, a divided plate and an oval platter (benchmarks/unseen_dishes.py),
    # physics labels of 120 presses each; the bundled model scored F1 0.936 there, the rigid footprint 0.621.
    dataset = dataset_file.load(Path(__file__).parents[1] / "data" / "unseen_v1.h5")
    local = evaluate(load_model("default"), dataset, use_splits=False, posed=False)
    rigid = evaluate(RigidFootprint(), dataset, use_splits=False, posed=False)
    assert sorted(d["maps"] for d in local["per_dish"].values()) == [120] * 4
    assert local["f1"] > 0.92 and local["f1"] > rigid["f1"] + 0.25
    assert min(d["f1"] for d in local["per_dish"].values()) > 0.87


def test_yaw_after_transform_names_the_same_placement():
    rng = np.random.default_rng(0)
    for _ in range(20):
        normal = random_upward_normal(rng)
        yaw = rng.uniform(-np.pi / 2, np.pi / 2)
        angle = rng.uniform(-np.pi, np.pi)
        rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
        moved = yaw_after_transform(normal, yaw, rotation)
        assert -np.pi / 2 <= moved <= np.pi / 2
        x_before = rotation @ tool_rotation(normal, yaw)[:, 0]
        x_after = tool_rotation(rotation @ normal, moved)[:, 0]
        assert abs(x_before @ x_after) == pytest.approx(1.0, abs=1e-9)  # same axis, maybe flipped


def _random_model(arch, backbone="heightmap", symmetry="average"):
    config = NetConfig(arch=arch, backbone=backbone, symmetry=symmetry)
    return LearnedContact(build_net(config, seed=1), config, bf16=False)  # float32 for the 1e-4 tests


def test_bfloat16_inference_keeps_the_maps(bowl_cloud):
    rng = np.random.default_rng(4)
    indices, yaws = rng.integers(0, len(bowl_cloud), 16), rng.uniform(-1.5, 1.5, 16)
    exact, fast = load_model("default"), load_model("default")
    exact.bf16, fast.bf16 = False, True
    p32, p16 = exact.predict(bowl_cloud, indices, yaws), fast.predict(bowl_cloud, indices, yaws)
    assert np.abs(p32 - p16).mean() < 2e-3
    assert ((p32 >= exact.threshold) == (p16 >= exact.threshold)).mean() > 0.995


def test_inference_net_gives_the_trained_nets_maps(bowl_cloud):
    rng = np.random.default_rng(5)
    indices, yaws = rng.integers(0, len(bowl_cloud), 16), rng.uniform(-1.5, 1.5, 16)
    model = load_model("default")
    model.bf16 = False
    fused = model.predict(bowl_cloud, indices, yaws)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in model.inference_net.modules())
    model.inference_net = model.net  # as trained: batch norms apart
    assert np.abs(fused - model.predict(bowl_cloud, indices, yaws)).max() < 1e-4
    maps = torch.randn(3, 5, 9, 9, requires_grad=True)
    for size in (17, 12):  # the U-Net's doubling (copies and means), and any other size
        upsampled = bilinear_upsample(maps, size)
        expected = F.interpolate(maps, size=(size, size), mode="bilinear", align_corners=True)
        assert torch.allclose(upsampled, expected, atol=1e-5)
        weights = torch.randn(size, size)
        gradient, = torch.autograd.grad((upsampled * weights).sum(), maps)  # it trains too
        assert torch.allclose(gradient, torch.autograd.grad((expected * weights).sum(), maps)[0], atol=1e-5)


def test_convolving_the_parts_is_convolving_their_concatenation():
    torch.manual_seed(0)
    block = _conv(12, 8)
    parts = torch.randn(4, 7, 17, 17), torch.randn(4, 5, 17, 17)
    for train in (True, False):  # batch statistics, then the running ones
        block.train(train)
        with torch.no_grad():
            assert torch.allclose(conv_of_concatenated(block, *parts), block(torch.cat(parts, 1)), atol=1e-5)


@pytest.mark.parametrize("config", [NetConfig(), NetConfig(backbone="pointnet"), NetConfig(arch="paper")],
                         ids=["heightmap", "pointnet", "paper"])
def test_maps_do_not_depend_on_how_many_are_predicted_at_once(bowl_cloud, config):
    rng = np.random.default_rng(7)
    indices, yaws = rng.integers(0, len(bowl_cloud), 12), rng.uniform(-1.5, 1.5, 12)
    model = LearnedContact(build_net(config, seed=1), config, bf16=False)
    alone = np.concatenate([model.predict(bowl_cloud, indices[k:k + 1], yaws[k:k + 1]) for k in range(12)])
    default = model.predict(bowl_cloud, indices, yaws)  # config.predict_batch at a time, padded to the widest
    assert np.abs(default - alone).max() < 1e-6
    assert np.abs(model.predict(bowl_cloud, indices, yaws, batch=5) - alone).max() < 1e-6
    assert alone[alone > 0].std() > 1e-4  # untrained, yet the maps vary more than the tolerance


def _trained_paper_net(steps=3):
    """Qi et al.'s network after a few training steps on random clouds: batch norms with statistics."""
    torch.manual_seed(0)
    net = build_net(NetConfig(arch="paper"))
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-2)
    for _ in range(steps):
        x = torch.randn(4, 256, 8) * 2 + 0.5
        loss = F.binary_cross_entropy_with_logits(net(x, torch.ones(4, 256, dtype=torch.bool)), (x[..., 0] > 0).float())
        optimiser.zero_grad()
        (loss + net.regularisation()).backward()
        optimiser.step()
    return net.eval()


def test_the_paper_net_is_qi_et_al_s_segmentation_network():
    net = build_net(NetConfig(arch="paper"))
    assert isinstance(net, PaperPointNet)
    widths = [unit[0].out_features for unit in net.mlp2]
    assert widths == [64, 128, 1024] and net.seg_global.in_features == 1024  # the 1024-d global feature
    assert [unit[0].out_features for unit in net.seg] == [256, 128] and net.seg_point.out_features == 512
    x, mask = torch.randn(2, 100, 8), torch.ones(2, 100, dtype=torch.bool)
    net.eval()
    with torch.no_grad():  # both transforms start as the identity
        assert torch.equal(net.input_transform(x, mask), torch.eye(3).expand(2, 3, 3))
    trained = _trained_paper_net()
    with torch.no_grad():
        turn = trained.input_transform(x, mask)
    assert not torch.allclose(turn, torch.eye(3).expand(2, 3, 3), atol=1e-3)  # it learns a transform
    trained.train()
    trained(x, mask)
    assert trained.regularisation() > 0  # and is pulled towards orthogonal


def test_the_paper_net_folds_its_batch_norms_and_ignores_padding():
    net = _trained_paper_net()
    model = LearnedContact(net, NetConfig(arch="paper"), bf16=False)
    x = torch.randn(3, 300, 8) * 2 + 0.5
    mask = torch.ones(3, 300, dtype=torch.bool)
    mask[1, 200:] = False
    with torch.no_grad():
        plain, folded = net(x, mask), model.inference_net(x, mask)
        alone = net(x[1:2, :200], mask[1:2, :200])
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in model.inference_net.modules())
    assert torch.allclose(plain, folded, atol=1e-4) and plain.std() > 0.01
    assert torch.allclose(plain[1, :200], alone[0], atol=1e-5)  # padded points change nothing
    # In training too: the batch statistics are the valid points'.
    net.train()
    with torch.no_grad():
        padded = net(x[:2], mask[:2])[1, :200]
        x[1, 200:] = 1e3
        assert torch.allclose(net(x[:2], mask[:2])[1, :200], padded, atol=1e-5)


def test_batches_side_by_side_give_the_maps_of_one_batch_at_a_time(bowl_cloud):
    rng = np.random.default_rng(3)
    indices, yaws = rng.integers(0, len(bowl_cloud), 40), rng.uniform(-1.5, 1.5, 40)
    model = load_model("default")
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one_thread = model.predict(bowl_cloud, indices, yaws, batch=4)
        torch.set_num_threads(2)
        side_by_side = model.predict(bowl_cloud, indices, yaws, batch=4)  # 10 batches on two threads
        assert torch.get_num_threads() == 2 and torch.is_grad_enabled()  # as they were
    finally:
        torch.set_num_threads(before)
    assert np.array_equal(side_by_side, one_thread)
    assert (one_thread >= model.threshold).sum(axis=1).min() > 10  # every map has a patch (rim presses: ~20 points)


@pytest.mark.parametrize("backbone, symmetry", [("heightmap", "average"), ("heightmap", "canonical"),
                                               ("pointnet", "average")])
def test_local_model_is_pose_invariant_and_paper_model_is_not(bowl, bowl_cloud, backbone, symmetry):
    rng = np.random.default_rng(2)
    indices = rng.integers(0, len(bowl_cloud), 6)
    yaws = rng.uniform(-1.5, 1.5, 6)
    angle = 0.9
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    shift = np.array([0.4, -0.2, 0.1])
    moved = PointCloud(bowl_cloud.points @ rotation.T + shift, bowl_cloud.normals @ rotation.T,
                       bowl_cloud.camera_position + shift, bowl_cloud.point_area)
    moved_yaws = [yaw_after_transform(bowl_cloud.normals[i], y, rotation) for i, y in zip(indices, yaws)]
    local = _random_model("local", backbone, symmetry)
    a, b = local.predict(bowl_cloud, indices, yaws), local.predict(moved, indices, moved_yaws)
    local_change = np.abs(a - b).max()
    assert a.shape == (6, len(bowl_cloud)) and local_change < 1e-4  # float32 rounding only
    # The sponge is symmetric under a half turn: yaw and yaw + 180 degrees are the same press.
    assert np.abs(local.predict(bowl_cloud, indices, yaws + np.pi) - a).max() < 1e-4
    far = np.linalg.norm(bowl_cloud.points - bowl_cloud.points[indices[0]], axis=1) > 0.14
    assert far.any() and np.all(a[0, far] == 0)
    paper = _random_model("paper")
    paper_change = np.abs(paper.predict(bowl_cloud, indices, yaws) - paper.predict(moved, indices, moved_yaws)).max()
    assert paper_change > 10 * local_change + 1e-5


def test_a_wide_cloud_s_patches_come_from_a_tree_and_are_the_same_to_the_bit(bowl_cloud, monkeypatch):
    # An 80 x 60 cm wavy sheet at 1 cm with tilted normals: wide enough for the tree.
    rng = np.random.default_rng(8)
    x, y = np.meshgrid(np.arange(-0.4, 0.4, 0.01), np.arange(-0.3, 0.3, 0.01))
    points = np.column_stack([x.ravel(), y.ravel(), 0.03 * np.sin(8 * x.ravel()) * np.cos(5 * y.ravel())])
    normals = np.array([random_upward_normal(rng) for _ in points])
    cloud = PointCloud(points, normals, np.array([0.0, 0.0, 1.0]), 1e-4)
    model = _random_model("local")
    half_width = model.net.half_width
    tree = patch_tree(cloud.points, half_width)
    assert tree is not None and patch_tree(bowl_cloud.points, half_width) is None
    indices = np.r_[rng.integers(0, len(points), 60), 0, len(points) - 1]  # corners too
    yaws = rng.uniform(-1.5, 1.5, len(indices))
    every, near = (patch_batch(points, normals, indices, yaws, half_width, tree=t) for t in (None, tree))
    assert np.array_equal(every[0], near[0]) and np.array_equal(every[1], near[1])
    assert all(np.array_equal(a, b) for a, b in zip(every[2], near[2]))
    assert 50 < min(len(c) for c in near[2]) and max(len(c) for c in near[2]) < len(points) / 5
    maps = model.predict(cloud, indices, yaws)
    monkeypatch.setattr("sponge.model.nets.patch_tree", lambda *args: None)
    assert np.array_equal(model.predict(cloud, indices, yaws), maps)


def test_canonical_height_map_sees_every_mirror_image_of_a_patch_alike(bowl_cloud):
    rng = np.random.default_rng(6)
    indices, yaws = rng.integers(0, len(bowl_cloud), 8), rng.uniform(-1.5, 1.5, 8)
    canonical, average = _random_model("local", symmetry="canonical"), _random_model("local")
    feats, mask, _ = patch_batch(bowl_cloud.points, bowl_cloud.normals, indices, yaws, canonical.net.half_width)
    feats, mask = torch.from_numpy(feats), torch.from_numpy(mask)
    with torch.no_grad():
        logits = canonical.net(feats, mask)
        mirrored_x = feats.clone()
        mirrored_x[..., [0, 3]] *= -1  # the patch mirrored along the sponge's short side
        assert torch.equal(canonical.net(mirrored_x, mask), logits)
        # Averaging over the half turn alone does not make a net blind to a mirror.
        assert (average.net(mirrored_x, mask) - average.net(feats, mask)).abs().max() > 1e-3
    moments = (canonical_mirror(mirrored_x, mask)[..., :2] * (feats[..., 2] * mask)[..., None]).sum(1)
    assert (moments >= 0).all()


def test_one_sampling_of_the_mean_map_is_the_mean_of_sampling_both_maps(bowl_cloud):
    # The forward pass samples the mean of the patch's map and the half-turned patch's map turned back,
    # once; by the definition each point averages the two maps sampled at its place and the turned place.
    rng = np.random.default_rng(9)
    indices, yaws = rng.integers(0, len(bowl_cloud), 8), rng.uniform(-1.5, 1.5, 8)
    net = _random_model("local").net
    feats, mask, _ = patch_batch(bowl_cloud.points, bowl_cloud.normals, indices, yaws, net.half_width)
    feats, mask = torch.from_numpy(feats), torch.from_numpy(mask)
    with torch.no_grad():
        logits = net(feats, mask)
        grid, top = net.rasterise(feats, mask)
        turned = grid.flip(2, 3) * grid.new_tensor(TURN_SIGN)[:, None, None]
        maps = net.unet(torch.cat([grid, turned]))
        where = (feats[..., :2] / (net.cell * (net.grid // 2)))[:, :, None, :]
        both = F.grid_sample(maps, torch.cat([where, -where]), mode="bilinear", align_corners=True)
        both = both.squeeze(-1).transpose(1, 2)
        scored = mask & (feats[..., 6] > 0.5)
        sampled = 0.5 * (both[:8] + both[8:])[scored]
        picked = feats[scored]
        z = picked[:, 2:3] / HEIGHT_SCALE
        odd = torch.stack([picked[:, 0] / net.half_width, picked[:, 1] / net.half_width, picked[:, 3], picked[:, 4]], -1)
        i, j = torch.triu_indices(4, 4)
        point = torch.cat([z, picked[:, 5:6], top[scored][:, None] - z, odd[:, i] * odd[:, j]], dim=1)
        expected = net.head(torch.cat([sampled, point], dim=1)).squeeze(-1)
    assert scored.sum() > 1000 and (both[:8] - both[8:])[scored].abs().max() > 1e-2  # the two maps differ
    assert torch.allclose(logits[scored], expected, atol=1e-5) and (logits[~scored] == -30).all()


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    path = tmp_path_factory.mktemp("models") / "tiny.h5"
    dishes = [(e, 12) for e in parse_dish_spec("plate:1", 0, TRAIN)]
    generate(path, dishes, seed=0, config=GenerateConfig(n_points=512), workers=2, progress=False)
    return path


def test_training_subsamples_keep_the_contact_and_the_labels():
    generator = torch.Generator().manual_seed(0)
    x = torch.zeros(3, 2048, 8)
    x[..., 0] = torch.arange(2048.0)
    x[[0, 1, 2], [5, 2000, 1000], 6:8] = torch.tensor([0.3, 0.9])
    y, m = (x[..., 0] % 7 == 0).float(), torch.ones(3, 2048, dtype=torch.bool)
    xs, ys, ms = contact_kept_subsample(x, y, m, 512, generator)
    assert xs.shape == (3, 512, 8) and ms.all()
    assert torch.equal((xs[..., 6:8] != 0).any(-1).sum(1), torch.ones(3, dtype=torch.long))  # the contact stays
    assert torch.equal(ys, (xs[..., 0] % 7 == 0).float()) and len(set(xs[0, :, 0].tolist())) == 512
    # Mirroring flips x and y with their normal components together, never z or the reach flag.
    patch = torch.randn(64, 10, 7)
    flipped = mirrored(patch, generator)
    assert torch.equal(flipped.abs(), patch.abs()) and torch.equal(flipped[..., [2, 5, 6]], patch[..., [2, 5, 6]])
    assert torch.equal(torch.sign(flipped[..., 0] * patch[..., 0]), torch.sign(flipped[..., 3] * patch[..., 3]))
    assert (flipped[..., 0] != patch[..., 0]).any()


def test_training_learns_and_round_trips(tiny_dataset, tmp_path):
    logs = []
    model = train(tiny_dataset, arch="local", out=tmp_path / "m", epochs=6, patience=10, log=logs.append)
    history = model.card["history"]
    assert history[-1]["loss"] < history[0]["loss"]
    card = json.loads((tmp_path / "m" / "card.json").read_text())
    assert card["dataset_identity"] == dataset_file.load(tiny_dataset).identity
    assert card["net"]["arch"] == "local" and 0.2 <= card["threshold"] <= 0.8
    loaded = load_model(tmp_path / "m")
    dish = next(iter(dataset_file.load(tiny_dataset).dishes.values()))
    cloud = PointCloud(dish.points, dish.normals, dish.camera_position, dish.point_area)
    idx, yaw = dish.presses["index"][:4], dish.presses["yaw"][:4]
    assert np.allclose(model.predict(cloud, idx, yaw), loaded.predict(cloud, idx, yaw))
    # Training further from these weights starts where the first run ended.
    further = train(tiny_dataset, arch="local", out=tmp_path / "m2", epochs=1, init=tmp_path / "m", log=logs.append)
    assert further.card["init"] == str(tmp_path / "m")
    assert further.card["history"][0]["loss"] < history[0]["loss"]
    with pytest.raises(Exception, match="not 'paper'"):
        train(tiny_dataset, arch="paper", out=tmp_path / "m3", epochs=1, init=tmp_path / "m", log=logs.append)
    # Weights are plain tensors: they load with weights_only=True.
    assert all(isinstance(v, torch.Tensor) for v in torch.load(tmp_path / "m" / "model.pt", weights_only=True).values())


@pytest.mark.parametrize("arch", ["local", "paper"])
def test_a_stopped_training_resumes_to_the_weights_of_one_never_stopped(tiny_dataset, tmp_path, arch):
    whole = train(tiny_dataset, arch=arch, out=tmp_path / "whole", epochs=4, log=lambda text: None)
    assert not (tmp_path / "whole" / CHECKPOINT).exists()  # gone once the model is saved

    def stop_in_epoch_3(text):
        if text.startswith("epoch   3"):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # stopped after epoch 3's training, before its checkpoint
        train(tiny_dataset, arch=arch, out=tmp_path / "cut", epochs=4, log=stop_in_epoch_3)
    assert (tmp_path / "cut" / CHECKPOINT).is_file() and not (tmp_path / "cut" / "model.pt").exists()
    with pytest.raises(InputError, match=r"other settings \(lr, seed\)"):
        train(tiny_dataset, arch=arch, out=tmp_path / "cut", epochs=4, lr=5e-4, seed=1, log=lambda text: None)
    logs = []
    resumed = train(tiny_dataset, arch=arch, out=tmp_path / "cut", epochs=4, log=logs.append)
    assert logs[0].startswith("train") and logs[1].startswith(f"resuming from {tmp_path / 'cut' / CHECKPOINT} "
                                                             "after epoch 2")
    assert [line[:9] for line in logs[2:4]] == ["epoch   3", "epoch   4"]
    # Every epoch's loss and validation F1 to the bit (the losses of epochs 3 and 4 need the optimiser's
    # moments, the schedule and the random generators carried over), and the best epoch's weights.
    assert resumed.card["history"] == whole.card["history"]
    for a, b in zip(whole.net.state_dict().values(), resumed.net.state_dict().values()):
        assert torch.equal(a, b)
    assert resumed.card["resumed_after_epochs"] == [2] and whole.card["resumed_after_epochs"] == []
    assert resumed.threshold == whole.threshold and not (tmp_path / "cut" / CHECKPOINT).exists()


def test_training_on_sparser_clouds_drops_points_and_widens_the_spacing_range(tiny_dataset, tmp_path, capsys):
    base = cloud_spacing(dataset_file.load(tiny_dataset))
    plain = train(tiny_dataset, out=tmp_path / "plain", epochs=1, log=lambda text: None)
    sparse = train(tiny_dataset, out=tmp_path / "sparse", epochs=1, drop_points=0.5, log=lambda text: None)
    assert plain.spacing_range == pytest.approx((base["min"], base["max"]))
    assert sparse.spacing_range == pytest.approx((base["min"], base["max"] / np.sqrt(0.5)))
    assert load_model(tmp_path / "sparse").spacing_range == sparse.spacing_range  # through the card
    assert sparse.card["settings"]["drop_points"] == 0.5
    # The same seed: the weights differ only because the patches lost points.
    assert any(not torch.equal(a, b) for a, b in zip(plain.net.state_dict().values(), sparse.net.state_dict().values()))
    for bad in (["--drop-points", "0.95"], ["--arch", "paper", "--drop-points", "0.3"]):
        out = tmp_path / "refused"
        assert main(["train", "--data", str(tiny_dataset), *bad, "--out", str(out)]) == 2 and not out.exists()
        err = capsys.readouterr().err.strip()
        assert "drop" in err and "\n" not in err


def test_evaluate_model_cli(tiny_dataset, tmp_path, capsys):
    assert main(["evaluate-model", "--data", str(tiny_dataset), "--model", "rigid", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert {"f1", "iou", "precision", "recall", "per_dish"} <= result.keys()
    assert 0 < result["f1"] < 1 and "posed" in result
    # The rigid footprint is pose invariant by construction.
    assert result["posed"]["f1"] == pytest.approx(result["seen"]["f1"], abs=0.02)
    assert main(["evaluate-model", "--data", str(tiny_dataset), "--model", str(tmp_path / "nothing")]) == 2
    assert "not a model folder" in capsys.readouterr().err


def test_train_cli_refuses_an_unknown_symmetry_before_writing(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["train", "--data", str(tiny_dataset), "--symmetry", "both", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown --symmetry 'both'" in err and "\n" not in err and not out.exists()


def test_distillation_targets_are_the_teachers_maps_of_each_training_press(tiny_dataset, tmp_path):
    from sponge.model.train import _arrays, distillation_targets, load_teacher

    config = NetConfig(symmetry="canonical")
    LearnedContact(build_net(config, seed=3), config).save(tmp_path / "teacher", {})
    teacher = load_teacher(tmp_path / "teacher", config)
    dataset = dataset_file.load(tiny_dataset)
    x, y, m = _arrays(dataset, "train", config)
    soft = distillation_targets([teacher], x, m, y, 1.0)
    assert torch.equal(distillation_targets([teacher], x, m, y, 0.0), y)
    assert torch.allclose(distillation_targets([teacher], x, m, y, 0.25), 0.75 * y + 0.25 * soft)
    # Row by row, the targets are what the teacher predicts through the contact-model interface (a
    # canonical teacher is mirror invariant, so its mirror view changes nothing).
    dish = next(iter(dataset.dishes.values()))
    cloud = PointCloud(dish.points, dish.normals, dish.camera_position, dish.point_area)
    rows = np.flatnonzero(dish.presses["converged"] & (dish.presses["split"] == TRAIN))
    maps = teacher.predict(cloud, dish.presses["index"][rows], dish.presses["yaw"][rows])
    for row, full in enumerate(maps):
        _, _, crops = patch_batch(dish.points, dish.normals, dish.presses["index"][rows[row:row + 1]],
                                  dish.presses["yaw"][rows[row:row + 1]], teacher.net.half_width)
        count = int(m[row].sum())
        assert count == len(crops[0]) and np.allclose(soft[row, :count].numpy(), full[crops[0]], atol=1e-5)
        assert not soft[row, count:].any()
    assert soft[m].std() > 0.01  # the teacher's maps vary, so the comparison above could fail


def test_distillation_targets_average_the_teachers_and_each_patchs_mirror_image(tiny_dataset, tmp_path):
    from sponge.model.train import _arrays, _scores, distillation_targets, load_teacher, mirrored_along_x

    config = NetConfig()  # the half-turn average: not mirror invariant by itself
    for seed in (3, 4):
        LearnedContact(build_net(config, seed=seed), config).save(tmp_path / f"t{seed}", {})
    teachers = [load_teacher(tmp_path / f"t{seed}", config) for seed in (3, 4)]
    x, y, m = _arrays(dataset_file.load(tiny_dataset), "train", config)
    soft = distillation_targets(teachers, x, m, y, 1.0)
    views = [_scores(t.inference_net, v, m) for t in teachers for v in (x, mirrored_along_x(x))]
    assert torch.allclose(soft, torch.stack(views).mean(0) * m, atol=1e-6)
    # Mirrored training patches get the same targets: the mean covers both views.
    assert torch.allclose(distillation_targets(teachers, mirrored_along_x(x), m, y, 1.0), soft, atol=1e-6)
    # ... which one view alone would not (so the two checks above could fail).
    assert (views[0] - views[1])[m].abs().max() > 1e-3


def test_match_confidence_finds_the_reference_share_and_keeps_every_point_on_its_side():
    import importlib.util

    spec = importlib.util.spec_from_file_location("match_confidence",
                                                  Path(__file__).parents[1] / "data" / "match_confidence.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    logits = torch.randn(20000, generator=torch.Generator().manual_seed(0)) * 2
    reference = float((torch.sigmoid(1.5 * logits) >= 0.9).float().mean())  # the same model, 1.5x as sure
    scale, share = script.smallest_scale(logits, reference)
    assert scale == 1.5 and share == reference
    assert script.smallest_scale(logits, 0.0) == (1.0, float((torch.sigmoid(logits) >= 0.9).float().mean()))
    config = NetConfig(threshold=0.4)
    model = LearnedContact(build_net(config, seed=3), config, bf16=False)
    scaled = script.scaled_model(model, 1.5, {"note": "x"})
    features, mask = torch.randn(4, 300, 7) * 0.03, torch.ones(4, 300, dtype=torch.bool)
    features[..., 6] = 1.0
    with torch.no_grad():
        before, after = model.inference_net(features, mask), scaled.inference_net(features, mask)
    assert torch.allclose(after, 1.5 * before, atol=1e-5) and before.std() > 1e-3
    assert scaled.threshold == pytest.approx(1 / (1 + np.exp(-1.5 * np.log(0.4 / 0.6)))) and scaled.card["note"] == "x"
    # The threshold moves with the logits: every point stays on its side of it.
    assert torch.equal(torch.sigmoid(after) >= scaled.threshold, torch.sigmoid(before) >= model.threshold)
    assert model.threshold == 0.4  # the model scaled is left as it was


def test_train_cli_distils_a_teacher_and_refuses_one_it_cannot_read(tiny_dataset, tmp_path, capsys):
    LearnedContact(build_net(NetConfig(), seed=3), NetConfig()).save(tmp_path / "teacher", {})
    pointnet = NetConfig(backbone="pointnet")
    LearnedContact(build_net(pointnet), pointnet).save(tmp_path / "pointnet", {})
    base = ["train", "--data", str(tiny_dataset), "--symmetry", "canonical", "--epochs", "1"]
    assert main([*base, "--teacher", str(tmp_path / "teacher"), "--out", str(tmp_path / "m")]) == 0
    card = json.loads((tmp_path / "m" / "card.json").read_text())
    assert card["teacher"] == [str(tmp_path / "teacher")] and card["teacher_weight"] == 0.5
    two = [str(tmp_path / "teacher"), str(tmp_path / "teacher")]
    assert main([*base, "--teacher", *two, "--out", str(tmp_path / "m2")]) == 0
    assert json.loads((tmp_path / "m2" / "card.json").read_text())["teacher"] == two
    capsys.readouterr()
    for extra, message in ((["--teacher", str(tmp_path / "pointnet")], "is a pointnet model"),
                           (["--teacher", str(tmp_path / "teacher"), "--teacher-weight", "2"], "in [0, 1]"),
                           (["--teacher", str(tmp_path / "none")], "not a model folder")):
        assert main([*base, *extra, "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err and not (tmp_path / "bad").exists()
