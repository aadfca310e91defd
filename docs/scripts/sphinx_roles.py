"""A Griffe extension for the API pages: the Sphinx roles of the docstrings (``:func:`~a.b.c```) as links.

mkdocstrings renders docstrings as Markdown, where a Sphinx role would print as text. Each role becomes an
optional cross-reference (mkdocs-autorefs' ``<autoref optional>``): a link where the object has an API page
entry, its name in code where it has none. ``~`` shows the last component only, as in Sphinx; a name that is
not fully qualified is looked up beside the documented object.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:func|class|meth|data|attr|mod|exc|obj):`(~?)([^`]+)`")


def link(match: re.Match[str], scope: str) -> str:
    short, target = match[1] == "~", match[2].strip().lstrip(".")
    title = target.split(".")[-1] if short else target
    identifier = target if target.split(".")[0] == "maglev_env" else f"{scope}.{target}"
    return f'<autoref identifier="{identifier}" optional><code>{title}</code></autoref>'


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring's Sphinx roles when Griffe loads the object."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is None or ":`" not in obj.docstring.value:
            return
        scope = obj.path if obj.is_module or obj.is_class or obj.parent is None else obj.parent.path
        obj.docstring.value = ROLE.sub(lambda match: link(match, scope), obj.docstring.value)
