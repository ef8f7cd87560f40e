"""A griffe extension for the API reference: Sphinx roles in the docstrings as inline code.

The docstrings cross-reference with Sphinx roles (``:class:`~smoothik.IK```), which mkdocstrings
would print as they are; this turns each into inline code of the name it shows (the last part
after a ``~``), so the pages read cleanly.  Used by ``mkdocs.yml`` only.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj):`(~?)([^`]+)`")


def _shown(match: re.Match[str]) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


class SphinxRolesAsCode(griffe.Extension):
    """Rewrite Sphinx roles in every docstring as inline code."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = ROLE.sub(_shown, obj.docstring.value)
