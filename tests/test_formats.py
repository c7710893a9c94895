"""docs/formats.md documents every field the loaders accept.

The accepted fields are read from the loaders themselves: the key sets that each `Fields.reject_unknown`
call of a loader module checks (evaluated in that module, so named constants count), the keys the plan
reader takes from a plan document, the fields of the dynamic report, and the dotted names of the
dynamic-stage options. Each must appear in backticks in its section of docs/formats.md.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import re
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORMATS = ROOT / "docs" / "formats.md"

#: docs/formats.md section (its "## " heading starts so) → the loader modules whose key sets it documents.
LOADERS = {
    "Environment": ["planner_core.scene"],
    "Robot profile": ["planner_core.robot.profile", "planner_core.robot.frame_map", "planner_core.robot.joints"],
    "Motion sequence": ["planner_core.sequence"],
    "Sweep": ["planner_core.sweep.spec"],
}


def sections() -> dict[str, str]:
    """The text of each "## " section of docs/formats.md, by heading."""
    parts = re.split(r"^## ", FORMATS.read_text(), flags=re.M)[1:]
    return {part.splitlines()[0].strip(): part for part in parts}


def section(title: str) -> str:
    found = [text for heading, text in sections().items() if heading.startswith(title)]
    assert len(found) == 1, f"docs/formats.md should have one section '## {title}…'"
    return found[0]


def documented_words(text: str) -> set[str]:
    """Every word (a dotted name is one word) in code: fenced examples and `spans`."""
    fenced = re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.M | re.S)
    inline = re.findall(r"`([^`\n]+)`", re.sub(r"^```[a-z]*\n.*?^```", "", text, flags=re.M | re.S))
    words = set()
    for span in fenced + inline:
        for word in re.findall(r"[A-Za-z_][A-Za-z0-9_.]*", span):
            words.add(word.strip("."))
    return words


def checked_key_sets(module_name: str) -> set[str]:
    """The keys of every `reject_unknown(...)` call in a module, its argument evaluated in the module."""
    module = importlib.import_module(module_name)
    keys = set()
    for node in ast.walk(ast.parse(inspect.getsource(module))):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "reject_unknown":
            keys |= set(eval(compile(ast.Expression(node.args[0]), module_name, "eval"), vars(module)))
    return keys


def keys_read(function) -> set[str]:
    """String keys a function reads from plain data: `x["key"]`, `x.get("key", …)`, `for k in ("a", …)`."""
    keys = set()
    for node in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(function)))):
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, str):
            keys.add(node.slice.value)
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
              and node.args and isinstance(node.args[0], ast.Constant)):
            keys.add(node.args[0].value)
        elif isinstance(node, ast.For) and isinstance(node.iter, ast.Tuple):
            keys |= {item.value for item in node.iter.elts if isinstance(item, ast.Constant)}
    return keys


def plan_keys() -> set[str]:
    """What the plan reader accepts: the document's keys, the dynamic block's, its report's fields."""
    from planner_core import plan_io
    from planner_core.dynamic.result import ContactSpan, DynamicPlan, DynamicReport, FrameTracking

    keys = set()
    for function in (plan_io.read_plan_document, plan_io.kinematic_plan_from_dict, plan_io.read_seeds,
                     DynamicPlan.from_json_dict, ContactSpan.from_json_dict):
        keys |= keys_read(function)
    return keys | {f.name for f in dataclasses.fields(DynamicReport)} | {f.name for f in dataclasses.fields(FrameTracking)}


def option_names() -> set[str]:
    """The dotted names `group.field` of the dynamic-stage options, as DynamicOptions.to_dict() gives them."""
    from planner_core.dynamic.options import DynamicOptions

    return {f"{group}.{name}" for group, values in DynamicOptions().to_dict().items() for name in values}


@pytest.mark.parametrize("title", LOADERS)
def test_every_field_a_loader_checks_is_documented(title):
    accepted = set().union(*(checked_key_sets(name) for name in LOADERS[title]))
    assert len(accepted) >= 5, f"found only {sorted(accepted)}: is reject_unknown still how the loader checks?"
    missing = accepted - documented_words(section(title))
    assert not missing, f"docs/formats.md '## {title}' does not mention: {', '.join(sorted(missing))}"


def test_every_field_of_a_plan_document_is_documented():
    missing = plan_keys() - documented_words(section("Plan"))
    assert not missing, f"docs/formats.md '## Plan' does not mention: {', '.join(sorted(missing))}"


def test_every_dynamic_option_is_documented():
    names = option_names()
    assert len(names) > 30
    missing = {name for name in names if f"`{name}`" not in section("Dynamic-stage options")}
    assert not missing, f"docs/formats.md '## Dynamic-stage options' does not list: {', '.join(sorted(missing))}"


def test_the_key_readers_find_keys():
    def reader(document):
        for key in ("a", "b"):
            document[key]
        return document["c"], document.get("d", 0)

    assert keys_read(reader) == {"a", "b", "c", "d"}
    assert "locked_joints" in checked_key_sets("planner_core.robot.profile")
    assert documented_words("`[reach] samples`, `solver.dt`") == {"reach", "samples", "solver.dt"}
    assert documented_words("```json\n{ \"version\": 1 }\n```\nthe `status`") == {"version", "status"}
