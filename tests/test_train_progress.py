"""The long commands' progress: a bar with ETA redrawn on a terminal, plain lines elsewhere."""

import io

import pytest

from training.progress import ProgressBar, format_duration


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_plain_lines_off_a_terminal_with_an_eta():
    clock = iter([0.0, 0.0, 10.0, 20.0])
    out = io.StringIO()
    bar = ProgressBar(100, "eval", stream=out, unit="trials", clock=lambda: next(clock))
    bar.start()  # t = 0
    bar.update(25, detail="success 0.50")  # t = 10 s: 2.5 trials/s, 75 left -> 30 s
    bar.update(50)  # t = 20 s: 50 left at 2.5/s -> 20 s
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines == ["eval [#####---------------]  25.0% 25/100 trials ETA 30s | success 0.50",
                     "eval [##########----------]  50.0% 50/100 trials ETA 20s"]


def test_time_limit_caps_the_eta():
    clock = iter([0.0, 0.0, 100.0])
    bar = ProgressBar(1000, "train", stream=io.StringIO(), time_limit_s=3600, clock=lambda: next(clock))
    bar.start(done=0, elapsed_s=3000)  # a resumed run that has 600 s of its limit left
    assert bar.eta_s(10, elapsed_s=3100) == pytest.approx(500.0)  # 9900 s by rate, 500 s by the limit


def test_terminal_redraws_in_place_and_scrolls_the_detail():
    out = _Terminal()
    bar = ProgressBar(10, "train", stream=out)
    bar.update(5, detail="it 5")
    bar.update(10)
    assert "\n" in out.getvalue() and out.getvalue().count("\r") == 3
    assert out.getvalue().split("\n")[0].strip() == "it 5"  # the detail scrolled above the bar
    assert not out.getvalue().endswith("\n")
    bar.close()
    assert out.getvalue().endswith("\n")


def test_format_duration():
    assert [format_duration(s) for s in (42, 185, 3720, float("nan"))] == ["42s", "3m05s", "1h02m", "?"]
