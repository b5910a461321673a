"""nodeil.lanes: which stages each side-by-side dvc repro lane gets."""

from nodeil.lanes import task_targets


def test_each_task_gets_its_own_stages_and_the_report_is_left_for_the_end():
    names = ["expert@peg", "expert@kits", "demos@peg", "ablate@peg", "demos@kits", "report", "sweep@kits"]
    got = task_targets(names, ["kits", "peg"])
    assert list(got) == ["kits", "peg"]  # lanes take tasks in base.tasks order
    assert got == {"kits": ["expert@kits", "demos@kits", "sweep@kits"], "peg": ["expert@peg", "demos@peg", "ablate@peg"]}
    assert not any("report" in t for ts in got.values() for t in ts)


def test_tasks_outside_base_tasks_are_not_run():
    assert task_targets(["expert@peg", "expert@old_task"], ["peg"]) == {"peg": ["expert@peg"]}


def test_a_stage_list_without_task_stages_gives_no_lanes():
    assert task_targets(["report"], ["peg"]) == {}
