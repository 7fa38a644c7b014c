"""The progress bar draws only on a terminal and never with --quiet."""

import io

from gcs.progress import ProgressBar


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_bar_draws_on_a_terminal_and_erases_itself():
    out = _Tty()
    bar = ProgressBar("route", 4, "legs", stream=out, width=8)
    bar.tick()
    bar.tick()
    assert "route [####....] 2/4 legs" in out.getvalue()
    bar.close()
    assert out.getvalue().endswith("\r\033[K")


def test_bar_is_silent_when_quiet_or_not_a_terminal():
    for stream, quiet in ((_Tty(), True), (io.StringIO(), False)):
        bar = ProgressBar("x", 3, stream=stream, quiet=quiet)
        bar.tick()
        bar.message("hello")
        bar.close()
        assert stream.getvalue() == ""


def test_bar_estimates_the_time_left_from_the_pace_so_far():
    now = [100.0]
    out = _Tty()
    bar = ProgressBar("sweep", 10, "tasks", stream=out, width=4, eta=True, clock=lambda: now[0])
    now[0] += 30.0
    bar.tick()
    bar.tick()                         # 2 tasks in 30 s → 8 more take 2 min
    assert out.getvalue().endswith("sweep [....] 2/10 tasks, ETA 2m00s")
    bar.update(10)
    assert out.getvalue().endswith("10/10 tasks")
