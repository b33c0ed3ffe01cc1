"""Task registry: the paper's 57 table categories + the 9 evaluation tasks, lookups and errors."""
from __future__ import annotations

from pathlib import Path

import pytest

from datagen import tasks as task_registry
from datagen.tasks import FAMILIES, all_tasks, eval_tasks, get_task, resolve_tasks
from slotnet.errors import UserError

EVAL_NAMES = {
    "bread in toaster", "bottle in organizer", "fruit in tray", "cup on saucer", "mug on coaster",
    "egg in egg steamer", "fruit in organizer", "utensil in utensil organizer", "muffin in muffin tray",
}


def test_registry_holds_the_paper_table_and_eval_tasks() -> None:
    specs = all_tasks()
    in_table = [t for t in specs if t.paper_images is not None]
    assert len(in_table) == 57
    assert len(specs) == 59  # 57 table rows + fruit in tray + cup on saucer
    assert {t.name for t in eval_tasks()} == EVAL_NAMES
    # column sums of the paper's table (the text quotes 2,138 photos over 67 categories; the 57 rows sum to 2,006)
    assert sum(t.paper_images for t in in_table) == 2006
    assert sum(t.paper_synthetic for t in in_table) == 156808
    assert all(t.family in FAMILIES for t in specs)
    assert len({t.slug for t in specs}) == len(specs)


@pytest.mark.parametrize(
    "name, images, synthetic",
    [
        ("egg in egg carton", 205, 36758),
        ("utensil in utensil organizer", 146, 14976),
        ("bottle in box", 28, 2927),
        ("battery in batter compartment", 20, 50),
        ("fruit in organizer", 155, 11303),
        ("cup on saucer", None, None),
    ],
)
def test_paper_counts(name: str, images: int | None, synthetic: int | None) -> None:
    spec = get_task(name)
    assert (spec.paper_images, spec.paper_synthetic) == (images, synthetic)


def test_lookup_by_slug_alias_and_case() -> None:
    assert get_task("Egg_In_Egg_Carton").name == "egg in egg carton"
    assert get_task("chocolate in organizer").name == "choclate in organier"
    spec = get_task("bread in toaster")
    assert spec.family == "narrow_slot" and spec.eval_task and spec.params["kind"] == "toaster"


def test_unknown_task_lists_close_matches() -> None:
    with pytest.raises(UserError) as err:
        get_task("egg in carton")
    message = str(err.value)
    assert "tasks.yaml" in message and "'egg in egg carton'" in message
    assert "\n" not in message


def test_resolve_tasks_all_and_duplicates() -> None:
    assert len(resolve_tasks(["all"])) == 59
    names = [t.name for t in resolve_tasks(["mug on coaster", "mug_on_coaster", "cup on saucer"])]
    assert names == ["mug on coaster", "cup on saucer"]
    with pytest.raises(UserError):
        resolve_tasks(["no such task"])


def test_env_override_and_bad_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    good = tmp_path / "tasks.yaml"
    good.write_text(
        "tasks:\n  - {name: cube in box, pick: cube, placement: box, family: grid_tray,"
        " params: {cavity: square, object: block}}\n"
    )
    monkeypatch.setenv(task_registry.TASKS_ENV, str(good))
    assert [t.name for t in all_tasks()] == ["cube in box"]
    assert get_task("cube in box").paper_images is None
    bad = tmp_path / "bad.yaml"
    bad.write_text("tasks:\n  - {name: x in y, pick: x, placement: y, family: shelf, params: {object: x}}\n")
    monkeypatch.setenv(task_registry.TASKS_ENV, str(bad))
    with pytest.raises(UserError, match=r"bad\.yaml: tasks\[0\].*family 'shelf'"):
        all_tasks()
