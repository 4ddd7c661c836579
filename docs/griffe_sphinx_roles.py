"""A griffe extension for the API reference: the package's docstrings use Sphinx roles
(``:class:`~reskill_rl.modules.StateNormalizer```, ``:func:`train```), which mkdocstrings'
Markdown would print literally; this rewrites each to inline code of its target (the last dotted
name after a ``~``, as Sphinx shows it). Written by hand because griffe and mkdocstrings have no
such option; loaded by ``mkdocs.yml`` (``extensions``)."""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension, Object

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|obj|exc|const):`(~?)([^`]+)`")


def markdown_code(docstring: str) -> str:
    """``docstring`` with every Sphinx role replaced by inline code of its target."""
    return ROLE.sub(lambda m: f"`{m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2)}`", docstring)


class SphinxRoles(Extension):
    """Rewrites Sphinx roles in every docstring once the object tree is built."""

    def on_object(self, *, obj: Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown_code(obj.docstring.value)
