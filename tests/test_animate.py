"""animate: the frames asked for, in GIF and MP4, side by side for compare, events marked;
a file that is not a run of the contract is one line."""

from __future__ import annotations

import imageio_ffmpeg
import pytest
from conftest import run_cli
from PIL import Image, ImageSequence

from auv_study.animate import frame_times


@pytest.fixture(scope="module")
def short_run(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("anim") / "helix.csv"
    done = run_cli("run", "helix", "--stop", "4", "--out", str(out), "--quiet")
    assert done.returncode == 0, done.stderr
    return out


def _frames(gif):
    with Image.open(gif) as image:
        return [frame.copy() for frame in ImageSequence.Iterator(image)]


def test_a_gif_has_one_frame_per_speed_over_fps_of_simulated_time(short_run, tmp_path):
    out = tmp_path / "run.gif"
    done = run_cli("animate", str(short_run), "--out", str(out), "--fps", "10", "--speed", "2")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == str(out)
    frames = _frames(out)
    assert len(frames) == 4.0 * 10 / 2 + 1 == len(frame_times(0.0, 4.0, 10, 2))
    assert frames[0].size == (520, 750)
    assert frames[0].tobytes() != frames[-1].tobytes()  # the vehicle moved


def test_progress_is_reported_per_frame(short_run, tmp_path):
    from auv_study.animate import animate_files

    seen = []
    animate_files([short_run], tmp_path / "p.gif", 5, 4.0, lambda k, n: seen.append((k, n)))
    assert seen == [(k, 6) for k in range(1, 7)]


def test_an_mp4_has_the_frames_too(short_run, tmp_path):
    out = tmp_path / "run.mp4"
    done = run_cli(
        "animate", str(short_run), "--out", str(out), "--fps", "5", "--speed", "1", "--quiet"
    )
    assert done.returncode == 0, done.stderr
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 21 and seconds == pytest.approx(4.2, abs=0.05)
    assert not list(tmp_path.glob(".run.partial*"))


def test_compare_animate_puts_the_controllers_side_by_side(fmu_dir, tmp_path):
    out = tmp_path / "both.gif"
    done = run_cli(
        "compare", "helix", "--stop", "2", "--out", str(tmp_path / "c"), "--quiet",
        "--animate", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    frames = _frames(out)
    assert frames[0].size == (1040, 750)  # two columns
    assert len(frames) == 2.0 * 20 / 4 + 1


@pytest.mark.slow
def test_events_are_marked_on_the_thrust_panels(fmu_dir, tmp_path):
    from auv_study.animate import _events
    from auv_study.figures import read_run

    csv = tmp_path / "loss.csv"
    done = run_cli("run", "helix-thruster-loss", "--stop", "25", "--out", str(csv), "--quiet")
    assert done.returncode == 0, done.stderr
    events = _events(read_run(csv))
    assert [(name, at) for name, at, _ in events] == [("loss", 20.0)]
    out = tmp_path / "loss.gif"
    done = run_cli("animate", str(csv), "--out", str(out), "--fps", "2", "--speed", "5", "--quiet")
    assert done.returncode == 0, done.stderr
    assert len(_frames(out)) == 11


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (("--out", "x.avi"), "--out {tmp}/x.avi: give a .gif or .mp4 file"),
        (("--out", "x.gif", "--fps", "0"), "--fps must be a positive whole number, not 0"),
        (("--out", "x.gif", "--speed", "1e-9"), "frames (run of 0.1 s at --fps 20 --speed 1e-09)"),
    ],
)
def test_bad_animate_options_are_one_line(fmu_dir, probe_fmus, tmp_path, args, needle):
    csv = tmp_path / "helix.csv"
    assert run_cli("run", "helix", "--stop", "0.1", "--out", str(csv), "--quiet").returncode == 0
    args = tuple(a if a.startswith("-") or "." not in a else f"{tmp_path}/{a}" for a in args)
    done = run_cli("animate", str(csv), *args, "--quiet")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and needle.format(tmp=tmp_path) in lines[0], lines


def test_a_csv_without_the_contract_columns_is_one_line(fmu_dir, tmp_path):
    csv = tmp_path / "other.csv"
    csv.write_text("time,a,b\n0.0,1.0,2.0\n")
    done = run_cli("animate", str(csv), "--out", str(tmp_path / "o.gif"))
    assert done.returncode == 2
    assert done.stderr.strip() == (
        f"cosim: error: {csv} lacks the columns x, y, z, psi, u, w ... of a run of the AUV "
        "contract (python -m cosim run writes them)"
    )
    assert not (tmp_path / "o.gif").exists()


def test_an_unwritable_output_is_one_line(short_run, tmp_path):
    (tmp_path / "afile").write_text("")
    done = run_cli("animate", str(short_run), "--out", str(tmp_path / "afile" / "a.gif"))
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"cosim: error: cannot write {tmp_path}")
