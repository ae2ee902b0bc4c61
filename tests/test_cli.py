import json
import subprocess
import sys

import pytest

from sponge.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "sponge.cli", *args], capture_output=True, text=True, timeout=300)


def test_press_json_and_png(tmp_path):
    png = tmp_path / "press.png"
    done = run("press", "--dish", "bowl", "--at", "0.0,0.0,0.004", "--yaw", "20", "--json", "--png", str(png))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    for key in ("converged", "net_force", "contact_points", "contact_area_cm2", "max_penetration_mm", "wall_time_s"):
        assert key in summary
    assert summary["converged"] is True
    assert summary["net_force"] == pytest.approx(5.0, rel=0.1)
    assert summary["contact_points"] > 20
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20000


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--dish", "bowl", "--index", "5000", "--yaw", "0"], "off the cloud"),
        (["--dish", "bowl", "--index", "3", "--yaw", "nan"], "finite"),
        (["--dish", "teapot", "--index", "3", "--yaw", "0"], "unknown dish"),
        (["--dish", "bowl", "--at", "1,2", "--yaw", "0"], "3 finite"),
        (["--dish", "bowl", "--index", "3", "--yaw", "0", "--force", "-1"], "positive"),
        (["--dish", "bowl", "--index", "3", "--yaw", "0", "--young", "-5"], "Young"),
        (["--dish", "bowl", "--yaw", "0"], "required"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, args, needle):
    code = main(["press", *args])
    err = capsys.readouterr().err
    assert code == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("args,needle", [
    (["plan", "--dish", "bowl", "--seed", "-1"], "--seed must be a whole number from 0"),
    (["benchmark", "--quick", "--seed", str(2**32)], "--seed must be a whole number from 0"),
    (["generate", "--dishes", "bowl:1", "--presses", "1", "--seed", "-3"], "--seed"),
    (["generate", "--dishes", "bowl:1", "--presses", "1", "--save-every", "0"], "--save-every must be positive"),
    (["train", "--data", "x.h5", "--arch", "local", "--seed", "-1"], "--seed"),
    (["train", "--data", "x.h5", "--arch", "local", "--lr", "-1"], "--lr (learning rate) must be positive"),
    (["train", "--data", "x.h5", "--arch", "local", "--patience", "0"], "--patience must be at least 1"),
    (["train", "--data", "x.h5", "--arch", "local", "--max-minutes", "-5"], "--max-minutes must be positive"),
])
def test_bad_numbers_are_refused_before_anything_is_written(tmp_path, capsys, args, needle):
    out = tmp_path / "out"
    assert main([*args, "--out", str(out / "x.h5" if args[0] == "generate" else out)]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("args,command", [
    (["press", "--dish", "bowl", "--index", "3", "--yaw", "0", "--bogus"], "sponge press"),
    (["dataset", "info", "x.h5", "--bogus"], "sponge dataset info"),
])
def test_an_unknown_option_names_the_command_it_was_given_to(capsys, args, command):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"sponge: error: unrecognized arguments: --bogus (see '{command} --help')"


def test_unreadable_mesh_exits_2(tmp_path, capsys):
    bad = tmp_path / "broken.stl"
    bad.write_text("solid nothing\nendsolid\n")
    assert main(["press", "--dish", str(bad), "--index", "0", "--yaw", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sponge: error:") and len(err.strip().splitlines()) == 1


def test_png_is_not_half_written_on_error(tmp_path, capsys):
    png = tmp_path / "keep.png"
    png.write_bytes(b"previous picture")
    assert main(["press", "--dish", "bowl", "--index", "99999", "--yaw", "0", "--png", str(png)]) == 2
    assert png.read_bytes() == b"previous picture"


@pytest.mark.parametrize("args", [
    ["plan", "--dish", "bowl", "--out", "{file}/plan"],
    ["press", "--dish", "bowl", "--index", "3", "--yaw", "0", "--png", "{file}/press.png"],
    ["generate", "--dishes", "bowl:1", "--presses", "1", "--out", "{file}/data.h5"],
    ["train", "--data", "x.h5", "--arch", "local", "--out", "{file}"],
    ["benchmark", "--quick", "--out", "{file}/bench"],
    ["press", "--dish", "bowl", "--index", "3", "--yaw", "0", "--png", "{folder}"],
])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(tmp_path, capsys, args):
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me")
    code = main([arg.format(file=a_file, folder=tmp_path) for arg in args])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(a_file) in err or str(tmp_path) in err
    assert a_file.read_text() == "keep me"


def test_a_file_system_refusal_is_one_line(monkeypatch, capsys):
    from sponge.data import dataset_file

    def refused(path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(dataset_file, "load", refused)
    assert main(["dataset", "info", "locked.h5"]) == 2
    assert capsys.readouterr().err.strip() == "sponge: error: Permission denied: 'locked.h5'"
