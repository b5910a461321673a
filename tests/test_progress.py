"""Progress bars in logs: one line per redraw, the count current beside the postfix, a final line."""

import time

from nodeil.pipeline.progress import bar


def test_a_log_gets_one_line_per_redraw_with_the_current_count(capsys):
    b = bar(range(40), desc="fit", mininterval=0.02)
    for i in b:
        time.sleep(0.002)
        if i == 5:
            b.set_postfix(loss="0.5")  # must not print the stale count (0/40) on its own
    err = capsys.readouterr().err
    assert "\r" not in err
    lines = err.strip().split("\n")
    assert lines[-1].startswith("fit: 100%") and "40/40" in lines[-1]  # left behind, not erased
    assert not any(" 0/40" in line and "loss" in line for line in lines)  # the postfix never beside a stale 0
    counts = [int(line.split("|")[2].split("/")[0]) for line in lines]
    assert counts == sorted(counts) and len(lines) >= 3
