"""Small study protocols for tests: anonymous entry, a consent text and one Likert item, around the conditions
and episodes a test needs."""

from __future__ import annotations

#: the final survey some tests walk through (one optional text item)
FINAL_SURVEY = """\
final_survey:
  title: End
  items: [{id: comments, kind: text, text: "Comments?", required: false}]
"""


def small_protocol(slug: str, conditions: list[str], episodes: str, extra: str = "") -> str:
    """Protocol YAML for study ``slug`` (titled "<Slug> study") with ``conditions`` (one flow mapping each),
    ``episodes`` (a flow mapping) and ``extra`` top-level YAML appended."""
    lines = [f"slug: {slug}", f"title: {slug.capitalize()} study", "conditions:"]
    lines += [f"  - {condition}" for condition in conditions]
    lines += [
        f"episodes: {episodes}",
        "entry: {prolific: false, links: false, anonymous: true}",
        "consent: {text: Please agree.}",
        "block_survey:",
        "  title: About this car",
        "  items: [{id: drove_well, kind: likert, text: It drove well.}]",
    ]
    return "\n".join(lines) + "\n" + extra
