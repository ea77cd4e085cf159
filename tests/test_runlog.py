from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from apprentice.progress import Progress, is_quiet, set_quiet
from apprentice.runlog import RunLog


def test_tensorboard_events_hold_the_logged_scalars(tmp_path):
    with RunLog(tmp_path / "run") as log:
        for step in range(3):
            log.scalars({"loss": 1.0 / (step + 1), "return": 10.0 * step}, step, prefix="train/")
        log.text("config", "lr=0.1")
    events = list((tmp_path / "run").glob("events.out.tfevents.*"))
    assert len(events) == 1
    acc = EventAccumulator(str(tmp_path / "run"))
    acc.Reload()
    assert sorted(acc.Tags()["scalars"]) == ["train/loss", "train/return"]
    assert [e.value for e in acc.Scalars("train/return")] == [0.0, 10.0, 20.0]
    assert [e.step for e in acc.Scalars("train/loss")] == [0, 1, 2]


def test_disabled_runlog_writes_nothing(tmp_path):
    with RunLog(None) as log:
        log.scalar("x", 1.0, 0)
    assert list(tmp_path.iterdir()) == []


def test_progress_can_be_silenced(monkeypatch, capsys):
    set_quiet(True)
    try:
        assert is_quiet()
        with Progress(total=3, description="work") as bar:
            bar.advance()
    finally:
        set_quiet(False)
    monkeypatch.setenv("APPRENTICE_QUIET", "1")
    assert is_quiet()
    monkeypatch.setenv("APPRENTICE_QUIET", "0")
    assert not is_quiet()
    assert capsys.readouterr().err == ""
