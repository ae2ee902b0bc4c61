import json

import numpy as np
import pytest
from PIL import Image

from sponge.cli import main

BLUE, GREY, WHITE = (30, 60, 200), (128, 128, 128), (235, 235, 235)


def _save(path, array):
    Image.fromarray(np.asarray(array, dtype=np.uint8)).save(path)
    return str(path)


@pytest.fixture
def photos(tmp_path):
    h, w = 120, 160
    yy, xx = np.mgrid[:h, :w]
    plate = (yy - 60) ** 2 + (xx - 80) ** 2 < 50**2
    before = np.full((h, w, 3), GREY)
    before[plate] = WHITE
    marker = plate & (xx < 100)  # blue marker over part of the plate
    before[marker] = BLUE
    before[:10, :10] = BLUE  # a blue thing on the table, outside the object
    after = before.copy()
    wiped = marker & (yy < 60)  # the top half of the marker is wiped clean
    after[wiped] = WHITE
    mask = np.where(plate[..., None], 255, 0).repeat(3, axis=2)
    return {"before": _save(tmp_path / "b.png", before), "after": _save(tmp_path / "a.png", after),
            "mask": _save(tmp_path / "m.png", mask), "n_marker": int(marker.sum()), "n_wiped": int(wiped.sum())}


def test_image_coverage_counts_marker_pixels_on_the_object(capsys, photos):
    assert main(["image-coverage", photos["before"], photos["after"], "--mask", photos["mask"], "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_before"] == photos["n_marker"]
    assert result["n_after"] == photos["n_marker"] - photos["n_wiped"]
    assert result["coverage_percent"] == pytest.approx(100 * photos["n_wiped"] / photos["n_marker"], abs=1e-3)
    # Without the mask the blue thing on the table counts too, so coverage reads lower.
    assert main(["image-coverage", photos["before"], photos["after"], "--json"]) == 0
    unmasked = json.loads(capsys.readouterr().out)
    assert unmasked["n_before"] == photos["n_marker"] + 100
    assert unmasked["coverage_percent"] < result["coverage_percent"]


def test_image_coverage_bad_input(capsys, photos, tmp_path):
    small = _save(tmp_path / "s.png", np.zeros((10, 10, 3)))
    cases = [
        ([photos["before"], str(tmp_path / "none.png")], "does not exist"),
        ([photos["before"], small], "differ in size"),
        ([photos["after"], photos["after"], "--hue", "0,20"], "no marker pixels"),  # red hue: nothing
        ([photos["before"], photos["after"], "--hue", "400,20"], "0..360"),
        ([photos["before"], photos["after"], "--mask", small], "size of the photos"),
    ]
    (tmp_path / "text.png").write_text("not an image")
    cases.append(([str(tmp_path / "text.png"), photos["after"]], "could not read image"))
    for args, needle in cases:
        assert main(["image-coverage", *args]) == 2
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, (args, err)
