import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from sponge.cli import main
from sponge.data import dataset_file, reader
from sponge.data.generate import GenerateConfig, generate
from sponge.data.jobs import HELDOUT, TRAIN, draw_press, parse_dish_spec
from sponge.exceptions import InputError
from sponge.sim.labels import LabelRule
from sponge.sim.sponge_body import SpongeSpec

SMALL = GenerateConfig(n_points=512)


def small_dishes(seed=0, presses=3):
    return [(e, presses) for e in parse_dish_spec("plate:1", seed, TRAIN)] + \
           [(e, 2) for e in parse_dish_spec("pan:1", seed, HELDOUT)]


def press_table(dataset):
    return {key: {name: dish.presses[name] for name in ("job", "index", "yaw", "converged", "contact", "net_force")}
            for key, dish in dataset.dishes.items()}


def assert_same_presses(a, b):
    ta, tb = press_table(a), press_table(b)
    assert ta.keys() == tb.keys()
    for key in ta:
        for name in ta[key]:
            assert np.array_equal(ta[key][name], tb[key][name]), (key, name)


def test_dish_spec_and_draws_are_deterministic(tmp_path):
    a = parse_dish_spec("bowl:2,plate:1", 7)
    assert [e.key for e in a] == ["bowl_00", "bowl_01", "plate_00"]
    assert a == parse_dish_spec("bowl:2,plate:1", 7)
    assert a[0].seed != parse_dish_spec("bowl:1", 8)[0].seed
    assert parse_dish_spec("bowl:1", 7, HELDOUT)[0].seed != a[0].seed  # held-out dishes are other dishes
    draws = [draw_press(7, "bowl_00", TRAIN, j, 2048, None, None, 5.0, 3e4) for j in range(400)]
    assert draws == [draw_press(7, "bowl_00", TRAIN, j, 2048, None, None, 5.0, 3e4) for j in range(400)]
    yaws = np.array([d.yaw for d in draws])
    assert yaws.min() >= -np.pi / 2 and yaws.max() <= np.pi / 2 and yaws.std() > 0.8
    splits = np.bincount([d.split for d in draws], minlength=3) / 400
    assert splits == pytest.approx([0.70, 0.15, 0.15], abs=0.07)
    ranged = draw_press(7, "bowl_00", TRAIN, 0, 2048, (1.0, 15.0), (5e3, 1e5), 5.0, 3e4)
    assert 1 <= ranged.force <= 15 and 5e3 <= ranged.young <= 1e5
    mesh = tmp_path / "cup.obj"
    mesh.write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    copies = parse_dish_spec(f"{mesh}:3", 7)
    assert [e.key for e in copies] == ["mesh_cup", "mesh_cup_01", "mesh_cup_02"]
    assert copies[0].stretch is None and copies[1].stretch != copies[2].stretch
    assert copies == parse_dish_spec(f"{mesh}:3", 7) and copies[1] != parse_dish_spec(f"{mesh}:3", 8)[1]
    assert copies[2].build().mesh.extents == pytest.approx(np.array(copies[2].stretch) * 0.1)
    for bad in ("bowl:x", "bowl:0", "teapot:3", "", "bowl:1,bowl:1", f"{mesh}:0", f"{mesh},{mesh}:2"):
        with pytest.raises(InputError):
            parse_dish_spec(bad, 0)


def test_generation_is_the_same_for_any_worker_count_and_resumes(tmp_path):
    one = generate(tmp_path / "one.h5", small_dishes(), seed=3, config=SMALL, workers=1, progress=False)
    two = generate(tmp_path / "two.h5", small_dishes(), seed=3, config=SMALL, workers=2, progress=False)
    assert_same_presses(one, two)
    for dish in one.dishes.values():
        assert dish.presses["converged"].sum() == dish.target_presses
        assert list(dish.presses["job"]) == list(range(dish.count))  # a prefix of the jobs, no gaps
    # Rerunning a finished file simulates nothing new and changes nothing.
    again = generate(tmp_path / "two.h5", small_dishes(), seed=3, config=SMALL, workers=2, progress=False)
    assert_same_presses(one, again)
    # Asking for more presses continues the same sequence.
    more = generate(tmp_path / "two.h5", small_dishes(presses=5), seed=3, config=SMALL, workers=2, progress=False)
    plate = more.dishes["plate_00"]
    assert plate.presses["converged"].sum() == 5
    first = one.dishes["plate_00"]
    assert np.array_equal(plate.presses["index"][: first.count], first.presses["index"])
    # A rerun that adds a dish says so in the file, beside the command that made it.
    assert dataset_file.summary(more)["extensions"] == []
    bowl = [(e, 1) for e in parse_dish_spec("bowl:1", 0, TRAIN)]
    grown = generate(tmp_path / "two.h5", small_dishes(presses=5) + bowl, seed=3, config=SMALL, workers=2,
                     progress=False, command=["sponge", "generate", "grow"])
    extensions = dataset_file.summary(grown)["extensions"]
    assert [e["added"] for e in extensions] == [["bowl_00"]] and extensions[0]["command"][-1] == "grow"
    assert np.array_equal(grown.dishes["plate_00"].presses["index"], plate.presses["index"])
    # A dish added but never pressed that a later command no longer names is dropped; pressed ones stay.
    pan = [(e, 0) for e in parse_dish_spec("pan:1", 0, TRAIN)]
    assert "pan_00" in generate(tmp_path / "two.h5", small_dishes(presses=5) + bowl + pan, seed=3, config=SMALL,
                                workers=1, progress=False).dishes
    cut = generate(tmp_path / "two.h5", small_dishes(presses=5), seed=3, config=SMALL, workers=1, progress=False,
                   command=["sponge", "generate", "cut"])
    assert "pan_00" not in dataset_file.load(tmp_path / "two.h5").dishes and "bowl_00" in cut.dishes
    assert dataset_file.summary(cut)["extensions"][-1]["dropped"] == ["pan_00"]


def test_ray_executor_matches_local(tmp_path):
    pytest.importorskip("ray")
    local = generate(tmp_path / "local.h5", small_dishes(), seed=5, config=SMALL, workers=2, progress=False)
    remote = generate(tmp_path / "ray.h5", small_dishes(), seed=5, config=SMALL, workers=2, executor="ray",
                      progress=False)
    assert_same_presses(local, remote)


def test_sigkill_then_rerun_gives_the_uninterrupted_result(tmp_path):
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-m", "sponge.cli", "generate", "--dishes", "plate:1", "--presses", "8",
           "--heldout", "pan:1", "--heldout-presses", "2", "--points", "512", "--seed", "9", "--workers", "2",
           "--save-every", "0.5", "--quiet", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 120
    saved = 0
    while time.time() < deadline and proc.poll() is None:
        time.sleep(0.3)
        if out.exists():
            try:
                saved = dataset_file.load(out).totals()["presses"]
            except InputError:
                pytest.fail("a reader saw a half-written dataset")
            if saved >= 3:
                break
    assert proc.poll() is None, "generation finished before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 0 < dataset_file.load(out).totals()["presses"] < 10
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    resumed = dataset_file.load(out)
    fresh = generate(tmp_path / "fresh.h5", [(e, 8) for e in parse_dish_spec("plate:1", 9, TRAIN)] +
                     [(e, 2) for e in parse_dish_spec("pan:1", 9, HELDOUT)],
                     seed=9, config=SMALL, workers=1, progress=False)
    assert_same_presses(resumed, fresh)
    assert not (tmp_path / "killed.h5.tmp").exists()


def test_other_settings_foreign_and_corrupt_files_are_refused(tmp_path, capsys):
    path = tmp_path / "data.h5"
    generate(path, small_dishes(presses=1), seed=1, config=SMALL, workers=1, progress=False)
    before = path.read_bytes()
    other = GenerateConfig(n_points=512, sponge=SpongeSpec(young=1e4))
    with pytest.raises(InputError, match="other settings"):
        generate(path, small_dishes(presses=1), seed=1, config=other, workers=1, progress=False)
    with pytest.raises(InputError, match="other settings"):
        generate(path, small_dishes(presses=1), seed=1, workers=1, progress=False,
                 config=GenerateConfig(n_points=512, rule=LabelRule(tolerance=0.002)))
    with pytest.raises(InputError, match="seed"):
        generate(path, small_dishes(presses=1), seed=2, config=SMALL, workers=1, progress=False)
    assert path.read_bytes() == before

    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    corrupt = tmp_path / "corrupt.h5"
    corrupt.write_bytes(b"\x89HDF\r\n\x1a\n" + b"garbage" * 10)
    for bad in (foreign, corrupt):
        content = bad.read_bytes()
        code = main(["generate", "--dishes", "plate:1", "--presses", "1", "--points", "512", "--quiet",
                     "--out", str(bad)])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert bad.read_bytes() == content


def test_info_reader_and_relabel(tmp_path, capsys):
    path = tmp_path / "data.h5"
    dataset = generate(path, small_dishes(presses=4), seed=2, config=SMALL, workers=2, progress=False)
    assert main(["dataset", "info", str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {"dishes", "presses", "converged", "failed", "per_dish"} <= info.keys()
    assert info["dishes"] == 2 and info["converged"] == 6
    assert info["presses"] == info["converged"] + info["failed"]
    assert info["per_dish"]["heldout_pan_00"]["role"] == "heldout"
    assert info["settings"]["sponge"]["young"] == SpongeSpec().young
    assert 0 < info["positive_fraction"] < 0.5
    assert main(["dataset", "info", str(path)]) == 0
    assert "plate_00" in capsys.readouterr().out

    loaded = dataset_file.load(path)
    train = list(reader.samples(loaded, "train")) + list(reader.samples(loaded, "val")) + \
        list(reader.samples(loaded, "test"))
    heldout = list(reader.samples(loaded, "heldout"))
    assert len(train) == 4 and len(heldout) == 2
    sample = heldout[0]
    assert sample.contact.shape == (512,) and sample.contact.any() and sample.force == 5.0
    plate = loaded.dishes["plate_00"]
    stored = plate.contact_maps()
    assert (reader.relabel(plate, SpongeSpec(), LabelRule()) == stored).mean() > 0.999
    wider = reader.relabel(plate, SpongeSpec(), LabelRule(tolerance=0.003))
    assert wider.sum() > stored.sum() and (wider | stored).sum() == wider.sum()  # wider tolerance: superset
    assert dataset.totals() == loaded.totals()


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--dishes", "teapot:2", "--presses", "3"], "neither a family"),
        (["--dishes", "bowl:two", "--presses", "3"], "integer"),
        (["--dishes", "bowl:1", "--presses", "0"], "at least 1"),
        (["--dishes", "bowl:1", "--presses", "3", "--force-range", "15,1"], "LOW,HIGH"),
        (["--dishes", "bowl:1", "--presses", "3", "--young-range", "1e4"], "2 finite"),
        (["--dishes", "bowl:1", "--presses", "3", "--executor", "spark"], "invalid choice"),
        (["--dishes", "missing.obj", "--presses", "3"], "does not exist"),
    ],
)
def test_generate_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, needle):
    code = main(["generate", *args, "--quiet", "--out", str(tmp_path / "x.h5")])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.h5").exists()


def test_generate_into_a_missing_folder_is_refused(tmp_path, capsys):
    code = main(["generate", "--dishes", "plate:1", "--presses", "1", "--quiet",
                 "--out", str(tmp_path / "nope" / "x.h5")])
    assert code == 2 and "does not exist" in capsys.readouterr().err


def test_dataset_picture(tmp_path):
    path = tmp_path / "data.h5"
    generate(path, small_dishes(presses=2), seed=4, config=SMALL, workers=1, progress=False)
    png = tmp_path / "maps.png"
    assert main(["dataset", "info", str(path), "--png", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10000
